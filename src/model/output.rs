//! What the network says about one window.

use crate::classes::{FaultClass, N_CLASSES};
use crate::variables::{Var, N_VARS};

/// Softmax outputs of the two heads for one window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inference {
    /// The paper's 6-class head: P(class), sums to 1.
    pub class_probs: [f32; N_CLASSES],
    /// The faulty-variable head: P(this variable is the faulty one), sums to 1.
    /// Meaningful only when the class is a fault.
    pub var_probs: [f32; N_VARS],
}

impl Inference {
    /// Most likely class and its probability.
    pub fn class(&self) -> (FaultClass, f32) {
        let (i, p) = argmax(&self.class_probs);
        (FaultClass::from_index(i).expect("index < N_CLASSES"), p)
    }

    /// Most likely faulty variable and its probability.
    pub fn variable(&self) -> (Var, f32) {
        let (i, p) = argmax(&self.var_probs);
        (Var::from_index(i).expect("index < N_VARS"), p)
    }
}

/// Index and value of the largest element (the first of ties).
pub(crate) fn argmax(xs: &[f32]) -> (usize, f32) {
    xs.iter()
        .copied()
        .enumerate()
        .fold((0, f32::NEG_INFINITY), |best, (i, x)| {
            if x > best.1 {
                (i, x)
            } else {
                best
            }
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_picks_the_most_likely() {
        let mut inf = Inference {
            class_probs: [0.1, 0.0, 0.0, 0.7, 0.2, 0.0],
            var_probs: [0.0; N_VARS],
        };
        inf.var_probs[Var::RollRate.index()] = 0.9;
        inf.var_probs[Var::Az.index()] = 0.1;
        assert_eq!(inf.class(), (FaultClass::Drift, 0.7));
        assert_eq!(inf.variable(), (Var::RollRate, 0.9));
    }
}
