//! What can go wrong in the simulator: a bad configuration, a bad given
//! airframe, or a numerical blow-up (a bug, reported rather than hidden).

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("simulator configuration: {0}")]
    Config(String),
    #[error("airframe: {0}")]
    Airframe(String),
    #[error("simulation diverged at t = {t_s:.4} s (vehicle clock): {what} is not finite")]
    Diverged { t_s: f64, what: &'static str },
}
