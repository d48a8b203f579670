//! Who is who on the link: our ids (component `component_id`, 191, of the
//! autopilot's system) and the autopilot's, learnt from its HEARTBEAT or
//! fixed by configuration; every incoming message is classified by them.

use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage};
use mavlink::MavHeader;

use super::config::{LinkConfig, SystemId};

/// Who sent a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// The autopilot we diagnose (its system, `autopilot_component`).
    Autopilot,
    /// Anyone else: ground stations, other components, other vehicles.
    Other,
    /// Ourselves, echoed back by a router.
    Own,
}

/// Our ids and the autopilot's; decides the origin of every message.
#[derive(Debug, Clone)]
pub struct Identity {
    component: u8,
    autopilot_component: u8,
    autopilot_system: Option<u8>,
}

impl Identity {
    pub fn new(cfg: &LinkConfig) -> Identity {
        Identity {
            component: cfg.component_id,
            autopilot_component: cfg.autopilot_component,
            autopilot_system: match cfg.system_id {
                SystemId::Auto => None,
                SystemId::Fixed(id) => Some(id),
            },
        }
    }

    /// (our system, our component), once our system id is known.
    pub fn our_ids(&self) -> Option<(u8, u8)> {
        self.autopilot_system.map(|s| (s, self.component))
    }

    /// (system, component) of the autopilot, once known.
    pub fn autopilot(&self) -> Option<(u8, u8)> {
        self.autopilot_system.map(|s| (s, self.autopilot_component))
    }

    /// The header our messages go out with (the crate fills the sequence).
    pub fn our_header(&self) -> Option<MavHeader> {
        self.our_ids().map(|(s, c)| MavHeader {
            system_id: u32::from(s),
            component_id: c,
            sequence: 0,
        })
    }

    /// Who sent this, as [`Identity::classify`] would say, without learning
    /// anything from it.
    pub fn peek(&self, header: &MavHeader, msg: &MavMessage) -> Origin {
        self.clone().classify(header, msg).0
    }

    /// Who sent this; the second value is true when this message made the
    /// autopilot known (its first HEARTBEAT, with an automatic system id).
    pub fn classify(&mut self, header: &MavHeader, msg: &MavMessage) -> (Origin, bool) {
        // MavHeader holds 32-bit system ids (a MAVLink 2 extension); ours are u8.
        let Ok(sys) = u8::try_from(header.system_id) else {
            return (Origin::Other, false);
        };
        let comp = header.component_id;
        let mut learnt = false;
        if self.autopilot_system.is_none() && comp == self.autopilot_component && sys != 0 {
            if let MavMessage::HEARTBEAT(h) = msg {
                // A GCS or companion heartbeat says MAV_AUTOPILOT_INVALID.
                if h.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID {
                    self.autopilot_system = Some(sys);
                    learnt = true;
                }
            }
        }
        let origin = if self.autopilot() == Some((sys, comp)) {
            Origin::Autopilot
        } else if self.our_ids() == Some((sys, comp)) {
            Origin::Own
        } else {
            Origin::Other
        };
        (origin, learnt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{MavType, ATTITUDE_DATA, HEARTBEAT_DATA};

    fn header(sys: u32, comp: u8) -> MavHeader {
        MavHeader {
            system_id: sys,
            component_id: comp,
            sequence: 0,
        }
    }

    fn heartbeat(autopilot: MavAutopilot) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            autopilot,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            ..Default::default()
        })
    }

    #[test]
    fn auto_identity_is_learnt_from_the_autopilot_heartbeat_only() {
        let mut id = Identity::new(&LinkConfig::default());
        assert_eq!(id.our_ids(), None);
        let att = MavMessage::ATTITUDE(ATTITUDE_DATA::default());
        assert_eq!(id.classify(&header(7, 1), &att), (Origin::Other, false));
        // A GCS heartbeat teaches nothing.
        let gcs = heartbeat(MavAutopilot::MAV_AUTOPILOT_INVALID);
        assert_eq!(id.classify(&header(255, 190), &gcs), (Origin::Other, false));
        assert_eq!(id.classify(&header(7, 1), &gcs), (Origin::Other, false));
        let ap = heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
        assert_eq!(id.classify(&header(7, 1), &ap), (Origin::Autopilot, true));
        assert_eq!(id.our_ids(), Some((7, 191)));
        assert_eq!(id.autopilot(), Some((7, 1)));
        assert_eq!(id.classify(&header(7, 1), &att), (Origin::Autopilot, false));
        // Another autopilot later does not take over.
        assert_eq!(id.classify(&header(9, 1), &ap), (Origin::Other, false));
        assert_eq!(id.classify(&header(7, 191), &att), (Origin::Own, false));
        assert_eq!(id.classify(&header(7, 154), &att), (Origin::Other, false));
        assert_eq!(id.classify(&header(300, 1), &att), (Origin::Other, false));
        let h = id.our_header().unwrap();
        assert_eq!((h.system_id, h.component_id), (7, 191));
    }

    #[test]
    fn fixed_identity_knows_everything_from_the_start() {
        let cfg = LinkConfig {
            system_id: SystemId::Fixed(3),
            ..LinkConfig::default()
        };
        let mut id = Identity::new(&cfg);
        assert_eq!(id.our_ids(), Some((3, 191)));
        let att = MavMessage::ATTITUDE(ATTITUDE_DATA::default());
        assert_eq!(id.classify(&header(3, 1), &att), (Origin::Autopilot, false));
        let ap = heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
        assert_eq!(id.classify(&header(1, 1), &ap), (Origin::Other, false));
    }
}
