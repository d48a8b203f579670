//! The vehicle's arming state through a DataFlash log, from its EV
//! (armed/disarmed events) and ARM records, so that a log's ticks on the
//! ground are what the daemon makes of them live: nothing to diagnose.
//!
//! The state follows the records in file order, as the ticks are made. Before
//! the first event the state is what that event changed it from: a log whose
//! first event is a disarm was recorded armed (ArduPilot logs from arming, or
//! the log is a segment cut mid-flight), one whose first event is an arm was
//! recorded on the ground.

use super::dataflash::{DfFormat, DfMessage};
use super::dataflash_names as names;

#[derive(Debug, Default)]
pub struct DfArming {
    state: Option<bool>,
    /// What the first arming event set (it tells the state before it).
    first_event: Option<bool>,
    /// The state at each tick so far.
    at_tick: Vec<Option<bool>>,
}

impl DfArming {
    /// A record: changes the state if it is an arming event.
    pub fn push(&mut self, format: &DfFormat, msg: &DfMessage) {
        let value = |column: &str| {
            format
                .column(column)
                .and_then(|c| msg.values.get(c))
                .and_then(|v| v.num())
        };
        let armed = match format.name.as_str() {
            names::EV => match value(names::EV_ID) {
                Some(id) if id == names::EV_ARMED => Some(true),
                Some(id) if id == names::EV_DISARMED => Some(false),
                _ => None,
            },
            names::ARM => value(names::ARM_STATE).map(|s| s != 0.0),
            _ => None,
        };
        if armed.is_some() {
            self.first_event = self.first_event.or(armed);
            self.state = armed;
        }
    }

    /// The state now (`None` before the first arming event).
    pub fn state(&self) -> Option<bool> {
        self.state
    }

    /// The state before the first arming event, as [`Self::finish`] fills
    /// it in (`None` while no event came).
    pub fn before_first_event(&self) -> Option<bool> {
        self.first_event.map(|first| !first)
    }

    /// A tick was made: it gets the state now.
    pub fn tick(&mut self) {
        self.at_tick.push(self.state);
    }

    /// The state at every tick; `None` for a log without arming events.
    pub fn finish(mut self) -> Option<Vec<Option<bool>>> {
        let before = !self.first_event?;
        let first = self
            .at_tick
            .iter()
            .position(Option::is_some)
            .unwrap_or(self.at_tick.len());
        self.at_tick[..first].fill(Some(before));
        Some(self.at_tick)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::logs::dataflash::DfValue;

    fn ev() -> DfFormat {
        DfFormat::new(10, 12, "EV", "QB", "TimeUS,Id")
    }

    fn arm() -> DfFormat {
        DfFormat::new(
            11,
            18,
            "ARM",
            "QBIBB",
            "TimeUS,ArmState,ArmChecks,Forced,Method",
        )
    }

    fn msg(f: &DfFormat, values: &[f64]) -> DfMessage {
        DfMessage {
            type_id: f.type_id,
            offset: 0,
            values: values.iter().map(|&v| DfValue::Num(v)).collect(),
        }
    }

    #[test]
    fn ev_ids_arm_and_disarm_and_other_events_change_nothing() {
        let (f, mut a) = (ev(), DfArming::default());
        a.tick();
        a.push(&f, &msg(&f, &[1e6, 10.0]));
        a.tick();
        a.push(&f, &msg(&f, &[2e6, 28.0])); // not an arming event
        a.tick();
        a.push(&f, &msg(&f, &[3e6, 11.0]));
        a.tick();
        // Before the first event (an arm): on the ground.
        assert_eq!(
            a.finish(),
            Some(vec![Some(false), Some(true), Some(true), Some(false)])
        );
    }

    #[test]
    fn a_log_whose_first_event_is_a_disarm_was_armed_before_it() {
        let (f, mut a) = (arm(), DfArming::default());
        a.tick();
        a.tick();
        a.push(&f, &msg(&f, &[1e6, 0.0, 0.0, 0.0, 0.0]));
        a.tick();
        a.push(&f, &msg(&f, &[2e6, 1.0, 0.0, 0.0, 0.0]));
        a.tick();
        assert_eq!(
            a.finish(),
            Some(vec![Some(true), Some(true), Some(false), Some(true)])
        );
        // A segment cut just before its disarm: every tick was armed, though
        // the event came after the last of them.
        let mut a = DfArming::default();
        a.tick();
        a.tick();
        a.push(&f, &msg(&f, &[1e6, 0.0, 0.0, 0.0, 0.0]));
        assert_eq!(a.finish(), Some(vec![Some(true), Some(true)]));
    }

    #[test]
    fn no_arming_event_no_arming_state() {
        let (f, mut a) = (ev(), DfArming::default());
        a.push(&f, &msg(&f, &[1e6, 28.0]));
        a.tick();
        assert_eq!(a.finish(), None);
        // An EV format without an Id column (a damaged FMT) is no event either.
        let g = DfFormat::new(10, 12, "EV", "QB", "TimeUS,Other");
        let mut a = DfArming::default();
        a.push(&g, &msg(&g, &[1e6, 10.0]));
        a.tick();
        assert_eq!(a.finish(), None);
    }
}
