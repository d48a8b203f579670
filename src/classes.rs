//! The six diagnosis classes of the paper (section 4.2), in the order of the
//! network's output.

use std::fmt;
use std::str::FromStr;

pub const N_CLASSES: usize = 6;

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
#[repr(usize)]
pub enum FaultClass {
    Healthy = 0,
    /// Output zero: the sensor died.
    Damage,
    /// Constant offset (+std of the variable).
    Bias,
    /// Linearly growing offset.
    Drift,
    /// Output stuck at a value.
    Lock,
    /// Output multiplied (x1.2).
    Scale,
}

impl FaultClass {
    pub const ALL: [FaultClass; N_CLASSES] = [
        FaultClass::Healthy,
        FaultClass::Damage,
        FaultClass::Bias,
        FaultClass::Drift,
        FaultClass::Lock,
        FaultClass::Scale,
    ];

    /// The five fault kinds (all but healthy).
    pub const FAULTS: [FaultClass; 5] = [
        FaultClass::Damage,
        FaultClass::Bias,
        FaultClass::Drift,
        FaultClass::Lock,
        FaultClass::Scale,
    ];

    pub const fn index(self) -> usize {
        self as usize
    }

    pub fn from_index(i: usize) -> Option<FaultClass> {
        FaultClass::ALL.get(i).copied()
    }

    pub const fn name(self) -> &'static str {
        match self {
            FaultClass::Healthy => "healthy",
            FaultClass::Damage => "damage",
            FaultClass::Bias => "bias",
            FaultClass::Drift => "drift",
            FaultClass::Lock => "lock",
            FaultClass::Scale => "scale",
        }
    }

    pub fn is_fault(self) -> bool {
        self != FaultClass::Healthy
    }
}

pub fn names() -> Vec<&'static str> {
    FaultClass::ALL.iter().map(|c| c.name()).collect()
}

impl fmt::Display for FaultClass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, thiserror::Error)]
#[error("unknown fault class '{0}' (expected healthy, damage, bias, drift, lock or scale)")]
pub struct UnknownClass(pub String);

impl FromStr for FaultClass {
    type Err = UnknownClass;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let l = s.trim().to_ascii_lowercase();
        FaultClass::ALL
            .iter()
            .copied()
            .find(|c| c.name() == l)
            .ok_or(UnknownClass(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_and_names_round_trip() {
        for (i, c) in FaultClass::ALL.iter().enumerate() {
            assert_eq!(c.index(), i);
            assert_eq!(c.name().parse::<FaultClass>().unwrap(), *c);
        }
        assert!("stuck".parse::<FaultClass>().is_err());
        assert!(!FaultClass::Healthy.is_fault());
        assert!(FaultClass::FAULTS.iter().all(|c| c.is_fault()));
    }
}
