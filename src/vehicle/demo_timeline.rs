//! The demo's live timeline: what a ground-station operator sees of the
//! daemon — its first message, its stream requests, every STATUSTEXT
//! (with onset → detection for a fault), and every few seconds its
//! NAMED_VALUE diagnosis — interleaved with the fault injections, on the
//! vehicle's flight time.

use std::collections::BTreeMap;
use std::io::Write;

use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavSeverity, MavState};
use mavlink::{MavHeader, Message};

use super::demo_score::{self, Announcement, Report};
use super::streams::stream;
use crate::classes::FaultClass;
use crate::faults::FaultSpec;
use crate::variables::Var;

type Out<'o> = &'o mut (dyn Write + Send);

fn severity_name(s: MavSeverity) -> String {
    format!("{s:?}")
        .trim_start_matches("MAV_SEVERITY_")
        .to_string()
}

fn state_name(s: MavState) -> String {
    format!("{s:?}")
        .trim_start_matches("MAV_STATE_")
        .to_string()
}

fn text_of<const N: usize>(t: &mavlink::types::CharArray<N>) -> String {
    String::from_utf8_lossy(t.split(|&b| b == 0).next().unwrap_or_default()).into_owned()
}

/// Onsets and ends in time order: (time, fault index, is onset).
fn markers(faults: &[FaultSpec]) -> Vec<(f64, usize, bool)> {
    let mut m: Vec<(f64, usize, bool)> = faults
        .iter()
        .enumerate()
        .flat_map(|(i, f)| [(f.onset_s, i, true), (f.end_s(), i, false)])
        .collect();
    m.sort_by(|a, b| a.0.total_cmp(&b.0));
    m
}

/// "SET_MESSAGE_INTERVAL RAW_IMU every 50 ms": a command as an operator
/// reads it.
fn command_text(cmd: MavCmd, p1: f32, p2: f32) -> String {
    let name = format!("{cmd:?}");
    let name = name.trim_start_matches("MAV_CMD_");
    let target = || {
        let id = p1 as u32;
        stream(id).map_or_else(|| format!("message {id}"), |s| s.name.to_string())
    };
    match cmd {
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL if p2 > 0.0 => {
            format!("{name} {} every {:.0} ms", target(), p2 / 1000.0)
        }
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => format!("{name} {} ({p2})", target()),
        MavCmd::MAV_CMD_REQUEST_MESSAGE => format!("{name} {}", target()),
        _ => name.to_string(),
    }
}

/// Prints the timeline as the vehicle's clock advances and the daemon's
/// messages arrive; keeps the announcements for the score.
pub struct Timeline<'a> {
    faults: &'a [FaultSpec],
    prefix: &'a str,
    /// How long after a fault's end an announcement still belongs to it.
    memory_s: f64,
    /// Print the NAMED_VALUE diagnosis this often (flight seconds; 0: never).
    values_every_s: f64,
    markers: Vec<(f64, usize, bool)>,
    next_marker: usize,
    announcements: Vec<Announcement>,
    online: bool,
    ints: BTreeMap<String, i32>,
    floats: BTreeMap<String, f32>,
    next_values_s: f64,
}

impl<'a> Timeline<'a> {
    pub fn new(
        faults: &'a [FaultSpec],
        prefix: &'a str,
        memory_s: f64,
        values_every_s: f64,
    ) -> Self {
        Timeline {
            faults,
            prefix,
            memory_s,
            values_every_s,
            markers: markers(faults),
            next_marker: 0,
            announcements: Vec::new(),
            online: false,
            ints: BTreeMap::new(),
            floats: BTreeMap::new(),
            next_values_s: 0.0,
        }
    }

    /// What the daemon announced, in the order heard.
    pub fn into_announcements(self) -> Vec<Announcement> {
        self.announcements
    }

    /// Whether anything was heard from the daemon.
    pub fn daemon_heard(&self) -> bool {
        self.online
    }

    /// Vehicle time has reached `t`: print the injections it passed (up to
    /// `end_s`, the end of the flight).
    pub fn clock(&mut self, out: Out, t: f64, end_s: f64) -> std::io::Result<()> {
        while let Some(&(tm, i, onset)) = self.markers.get(self.next_marker) {
            if tm > t || tm > end_s {
                break;
            }
            self.next_marker += 1;
            let f = &self.faults[i];
            if onset {
                writeln!(
                    out,
                    "[{tm:6.1} s] >>> injecting {} on {} (until {:.0} s)",
                    f.class,
                    f.var,
                    f.end_s()
                )?;
            } else {
                writeln!(
                    out,
                    "[{tm:6.1} s] <<< {} {} removed: {} healthy again",
                    f.class, f.var, f.var
                )?;
            }
        }
        Ok(())
    }

    /// The fault whose (memory-extended) span holds `t`.
    fn fault_at(&self, t: f64) -> Option<&FaultSpec> {
        self.faults
            .iter()
            .find(|f| t >= f.onset_s && t < f.end_s() + self.memory_s)
    }

    /// A message from the daemon, heard at flight time `t`.
    pub fn heard(
        &mut self,
        out: Out,
        t: f64,
        header: &MavHeader,
        msg: &MavMessage,
    ) -> std::io::Result<()> {
        if !self.online {
            self.online = true;
            let what = match msg {
                MavMessage::HEARTBEAT(h) => format!("HEARTBEAT, {}", state_name(h.system_status)),
                m => m.message_name().to_string(),
            };
            writeln!(
                out,
                "[{t:6.1} s] daemon online: system {} component {} (first message: {what})",
                header.system_id, header.component_id,
            )?;
        }
        match msg {
            MavMessage::COMMAND_LONG(c) => writeln!(
                out,
                "[{t:6.1} s] daemon asks: {}",
                command_text(c.command, c.param1, c.param2)
            ),
            MavMessage::STATUSTEXT(s) => self.statustext(out, t, s.severity, &text_of(&s.text)),
            MavMessage::NAMED_VALUE_INT(v) => {
                self.ints.insert(text_of(&v.name), v.value);
                Ok(())
            }
            MavMessage::NAMED_VALUE_FLOAT(v) => {
                let name = text_of(&v.name);
                // diag_fill is the last of each burst: the set is complete.
                let last = name == "diag_fill";
                self.floats.insert(name, v.value);
                if last && self.values_every_s > 0.0 && t >= self.next_values_s {
                    self.next_values_s =
                        ((t / self.values_every_s).floor() + 1.0) * self.values_every_s;
                    writeln!(out, "[{t:6.1} s] values   {}", self.values_text())?;
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }

    /// The NAMED_VALUE diagnosis in words (see `diagnosis::report`).
    fn values_text(&self) -> String {
        let int = |k: &str| self.ints.get(k).copied();
        let conf = self.floats.get("diag_conf").copied().unwrap_or(0.0);
        let fill = self.floats.get("diag_fill").copied().unwrap_or(0.0);
        let class = int("diag_cls")
            .and_then(|c| usize::try_from(c).ok())
            .and_then(FaultClass::from_index);
        let var = int("diag_var")
            .and_then(|v| usize::try_from(v).ok())
            .and_then(Var::from_index);
        match int("diag_state") {
            Some(0) if fill >= 1.0 => "warming up: window full, no confident answer yet".into(),
            Some(0) => format!("warming up, window {:.0}%", fill * 100.0),
            Some(1) => format!("healthy, p {conf:.2}"),
            Some(2) => format!(
                "FAULT {} {}, p {conf:.2}",
                class.map_or("?", |c| c.name()),
                var.map_or("?".to_string(), |v| v.to_string())
            ),
            Some(3) => "telemetry stale".to_string(),
            Some(4) => "idle (vehicle disarmed)".to_string(),
            other => format!("diag_state {other:?}"),
        }
    }

    fn statustext(
        &mut self,
        out: Out,
        t: f64,
        severity: MavSeverity,
        text: &str,
    ) -> std::io::Result<()> {
        let Some(a) = demo_score::parse(self.prefix, t, severity, text) else {
            return Ok(());
        };
        let note = match &a.report {
            Report::Fault { .. } => match self.fault_at(t) {
                Some(f) => format!(
                    "   ← {} {} injected at {:.0} s: +{:.1} s",
                    f.class,
                    f.var,
                    f.onset_s,
                    t - f.onset_s
                ),
                None => "   ← no fault injected: FALSE ALARM".to_string(),
            },
            _ => String::new(),
        };
        writeln!(
            out,
            "[{t:6.1} s] {:<8} {text}{note}",
            severity_name(a.severity)
        )?;
        self.announcements.push(a);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{NAMED_VALUE_FLOAT_DATA, NAMED_VALUE_INT_DATA};

    fn header() -> MavHeader {
        MavHeader {
            system_id: 1,
            component_id: 191,
            sequence: 0,
        }
    }

    fn int(name: &str, value: i32) -> MavMessage {
        MavMessage::NAMED_VALUE_INT(NAMED_VALUE_INT_DATA {
            time_boot_ms: 0,
            value,
            name: name.into(),
        })
    }

    fn float(name: &str, value: f32) -> MavMessage {
        MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
            time_boot_ms: 0,
            value,
            name: name.into(),
        })
    }

    fn burst(state: i32, cls: i32, var: i32, conf: f32, fill: f32) -> Vec<MavMessage> {
        vec![
            int("diag_state", state),
            int("diag_cls", cls),
            int("diag_var", var),
            float("diag_conf", conf),
            float("diag_fill", fill),
        ]
    }

    #[test]
    fn named_values_are_printed_in_words_at_most_once_a_period() {
        let faults = [FaultSpec::new(Var::Az, FaultClass::Bias, 20.0).with_duration(10.0)];
        let mut tl = Timeline::new(&faults, "uavdiag", 15.0, 10.0);
        let mut out = Vec::new();
        let bursts = [
            (1.0, burst(0, -1, -1, 0.0, 0.4)),
            (1.5, burst(1, 0, -1, 0.98, 1.0)),
            (12.0, burst(1, 0, -1, 0.97, 1.0)),
            (23.0, burst(2, 2, Var::Az.index() as i32, 0.96, 1.0)),
        ];
        for (t, msgs) in &bursts {
            for m in msgs {
                tl.heard(&mut out, *t, &header(), m).unwrap();
            }
        }
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().filter(|l| l.contains("values")).collect();
        assert_eq!(
            lines,
            [
                "[   1.0 s] values   warming up, window 40%",
                "[  12.0 s] values   healthy, p 0.97",
                "[  23.0 s] values   FAULT bias az, p 0.96",
            ],
            "{text}"
        );
    }

    #[test]
    fn commands_and_the_first_message_are_shown() {
        assert_eq!(
            command_text(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 27.0, 50_000.0),
            "SET_MESSAGE_INTERVAL RAW_IMU every 50 ms"
        );
        let hb = crate::diagnosis::report::heartbeat(&crate::diagnosis::decide::State::Idle);
        let mut tl = Timeline::new(&[], "uavdiag", 15.0, 0.0);
        let mut out = Vec::new();
        tl.heard(&mut out, 0.5, &header(), &hb).unwrap();
        tl.heard(&mut out, 1.5, &header(), &hb).unwrap();
        assert!(tl.daemon_heard());
        assert_eq!(
            String::from_utf8(out).unwrap(),
            "[   0.5 s] daemon online: system 1 component 191 (first message: HEARTBEAT, STANDBY)\n"
        );
    }
}
