//! SIM_ faults set and cleared by the ground station on a flight clock:
//! each is set once its time has come (AT seconds after the clock's origin)
//! and set back to 0 after FOR seconds. `record` counts from the take-off,
//! `demo --autopilot` from the arming.

use super::ground_station::GroundStation;
use super::scripted_flight::secs;
use super::sim_fault::SimFault;

/// A fault as it was flown.
#[derive(Debug, Clone)]
pub struct FaultFlown {
    pub fault: SimFault,
    /// Vehicle time just before the PARAM_SET (ms).
    pub set_ms: u32,
    pub cleared_ms: Option<u32>,
}

/// The planned faults and what became of them.
#[derive(Debug, Clone, Default)]
pub struct FaultSchedule {
    pub planned: Vec<SimFault>,
    pub flown: Vec<FaultFlown>,
}

impl FaultSchedule {
    pub fn new(planned: Vec<SimFault>) -> FaultSchedule {
        FaultSchedule {
            planned,
            flown: Vec::new(),
        }
    }

    /// Sets the faults that are due at the vehicle's time, counted from
    /// `origin_ms`, and clears the ones that are over; `say` hears each.
    pub async fn set_due(
        &mut self,
        gs: &mut GroundStation,
        origin_ms: u32,
        say: &mut dyn FnMut(&str),
    ) -> anyhow::Result<()> {
        let since_s = secs(gs.now_ms().saturating_sub(origin_ms));
        for fault in &self.planned {
            match self.flown.iter_mut().find(|f| f.fault == *fault) {
                None if since_s >= fault.at_s => {
                    let set_ms = gs.set_param(&fault.param, fault.value).await?;
                    say(&format!("{fault} set at {:.1} s", secs(set_ms)));
                    self.flown.push(FaultFlown {
                        fault: fault.clone(),
                        set_ms,
                        cleared_ms: None,
                    });
                }
                Some(f) if f.cleared_ms.is_none() => {
                    if let Some(d) = fault.for_s {
                        if since_s >= fault.at_s + d {
                            let t = gs.set_param(&fault.param, 0.0).await?;
                            say(&format!("{} cleared at {:.1} s", fault.param, secs(t)));
                            f.cleared_ms = Some(t);
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(())
    }
}
