//! The difference layer (paper section 3.3): backward differences of order
//! 0..=D of every node's series, stacked as D + 1 channels; with
//! `stuck_zero` two indicator channels follow (see
//! [`super::ModelConfig::stuck_zero`]).

use candle_core::{bail, Device, Result, Tensor};

use super::config::TemporalPadding;

/// Δ⁰x = x, Δᵏx(t) = Δᵏ⁻¹x(t) − Δᵏ⁻¹x(t − 1). No parameters.
#[derive(Debug, Clone)]
pub struct Difference {
    order: usize,
    padding: TemporalPadding,
    stuck_zero: bool,
    /// `[1, 1, 1, N]`: each node's normalised value of the raw 0, where the
    /// zero indicator fires; NaN (never equal) where it is off.
    zero_levels: Option<Tensor>,
}

impl Difference {
    pub fn new(order: usize, padding: TemporalPadding) -> Self {
        Difference {
            order,
            padding,
            stuck_zero: false,
            zero_levels: None,
        }
    }

    /// Adds the stuck and zero indicator channels; the zero levels must be
    /// set ([`Self::set_zero_levels`]) before the first forward.
    pub fn with_stuck_zero(mut self) -> Self {
        self.stuck_zero = true;
        self
    }

    /// The highest order D.
    pub fn order(&self) -> usize {
        self.order
    }

    /// Whether the indicator channels follow the orders.
    pub fn stuck_zero(&self) -> bool {
        self.stuck_zero
    }

    /// Where the zero indicator fires, per node: the normalised value that
    /// the raw 0 becomes ([`super::ModelMeta::zero_levels`]); NaN turns a
    /// node's indicator off. The input must hold exactly these values (the
    /// same arithmetic), so a dead output is recognised bit for bit.
    pub fn set_zero_levels(&mut self, levels: &[f32], device: &Device) -> Result<()> {
        self.zero_levels = Some(Tensor::from_slice(levels, (1, 1, 1, levels.len()), device)?);
        Ok(())
    }
}

impl candle_nn::Module for Difference {
    /// `[B, 1, T, N]` → `[B, D + 1, T', N]`.
    ///
    /// Same: T' = T; Δᵏ is undefined at the first k ticks and is zero there
    /// (so the last T − D columns equal the valid output). Valid: T' = T − D,
    /// the columns where every order is defined.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (_, c, t, _) = x.dims4()?;
        if c != 1 {
            bail!("difference layer expects one input channel, got {c}");
        }
        if t <= self.order {
            bail!(
                "difference layer of order {} needs more than {} time steps, got {t}",
                self.order,
                self.order
            );
        }
        let mut orders = Vec::with_capacity(self.order + 1);
        orders.push(x.clone());
        for k in 1..=self.order {
            let prev = &orders[k - 1];
            let len = t - k;
            let next = (prev.narrow(2, 1, len)? - prev.narrow(2, 0, len)?)?;
            orders.push(next);
        }
        // (channel, the order it is aligned with: its first k ticks undefined).
        let mut channels: Vec<(Tensor, usize)> = orders.iter().cloned().zip(0..).collect();
        if self.stuck_zero {
            let Some(levels) = &self.zero_levels else {
                bail!("the difference layer's zero levels are not set (stuck_zero is on)");
            };
            if levels.dim(3)? != x.dim(3)? {
                bail!("{} zero levels for {} nodes", levels.dim(3)?, x.dim(3)?);
            }
            let stuck = orders[1].eq(0f64)?.to_dtype(x.dtype())?;
            let zero = x
                .broadcast_eq(&levels.to_dtype(x.dtype())?)?
                .to_dtype(x.dtype())?;
            channels.push((stuck, 1));
            channels.push((zero, 0));
        }
        let aligned = channels
            .iter()
            .map(|(d, k)| match self.padding {
                TemporalPadding::Same => d.pad_with_zeros(2, *k, 0),
                TemporalPadding::Valid => d.narrow(2, self.order - k, t - self.order),
            })
            .collect::<Result<Vec<_>>>()?;
        Tensor::cat(&aligned, 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use candle_nn::Module;

    fn series(values: &[f32]) -> Tensor {
        // One node, one batch: [1, 1, T, 1].
        Tensor::from_slice(values, (1, 1, values.len(), 1), &Device::Cpu).unwrap()
    }

    fn channel(y: &Tensor, k: usize) -> Vec<f32> {
        y.narrow(1, k, 1)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap()
    }

    #[test]
    fn orders_are_backward_differences_zero_where_undefined() {
        // x = t²: Δ¹ = 2t − 1, Δ² = 2, Δ³ = 0.
        let x: Vec<f32> = (0..6).map(|t| (t * t) as f32).collect();
        let y = Difference::new(3, TemporalPadding::Same)
            .forward(&series(&x))
            .unwrap();
        assert_eq!(y.dims(), [1, 4, 6, 1]);
        assert_eq!(channel(&y, 0), x);
        assert_eq!(channel(&y, 1), [0., 1., 3., 5., 7., 9.]);
        assert_eq!(channel(&y, 2), [0., 0., 2., 2., 2., 2.]);
        assert_eq!(channel(&y, 3), [0., 0., 0., 0., 0., 0.]);
    }

    #[test]
    fn valid_keeps_the_last_columns_of_same() {
        let x: Vec<f32> = (0..10)
            .map(|t| ((t * 7) % 5) as f32 - 0.5 * t as f32)
            .collect();
        let same = Difference::new(4, TemporalPadding::Same)
            .forward(&series(&x))
            .unwrap();
        let valid = Difference::new(4, TemporalPadding::Valid)
            .forward(&series(&x))
            .unwrap();
        assert_eq!(valid.dims(), [1, 5, 6, 1]);
        let tail = same.narrow(2, 4, 6).unwrap();
        let diff = (tail - &valid).unwrap().abs().unwrap().max_all().unwrap();
        assert_eq!(diff.to_scalar::<f32>().unwrap(), 0.0);
        // Δ⁴ at the last tick by the binomial formula.
        let t = 9;
        let want = x[t] - 4. * x[t - 1] + 6. * x[t - 2] - 4. * x[t - 3] + x[t - 4];
        assert_eq!(*channel(&valid, 4).last().unwrap(), want);
    }

    #[test]
    fn stuck_and_zero_indicators_fire_exactly() {
        // Node 0: 0 at ticks 0..2, then 1, 1 (stuck), 3; node 1 never zero.
        let x: [f32; 12] = [0., 5., 0., 5., 2., 5., 1., 5.5, 1., 6., 3., 6.];
        let x = Tensor::from_slice(&x, (1, 1, 6, 2), &Device::Cpu).unwrap();
        let mut d = Difference::new(2, TemporalPadding::Same).with_stuck_zero();
        assert!(d.forward(&x).is_err(), "forward without zero levels");
        d.set_zero_levels(&[0.0, f32::NAN], &Device::Cpu).unwrap();
        let y = d.forward(&x).unwrap();
        assert_eq!(y.dims(), [1, 5, 6, 2]);
        let node = |k: usize, n: usize| -> Vec<f32> {
            y.narrow(1, k, 1)
                .unwrap()
                .narrow(3, n, 1)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap()
        };
        // Stuck: Δ¹ = 0 from tick 1 on; tick 0 has no Δ¹ (padded 0).
        assert_eq!(node(3, 0), [0., 1., 0., 0., 1., 0.]);
        assert_eq!(node(3, 1), [0., 1., 1., 0., 0., 1.]);
        assert_eq!(node(4, 0), [1., 1., 0., 0., 0., 0.]);
        assert_eq!(node(4, 1), [0.; 6], "a NaN level never fires");
        // Valid keeps the last columns, as for the orders.
        let mut v = Difference::new(2, TemporalPadding::Valid).with_stuck_zero();
        v.set_zero_levels(&[0.0, f32::NAN], &Device::Cpu).unwrap();
        let yv = v.forward(&x).unwrap();
        let tail = y.narrow(2, 2, 4).unwrap();
        let diff = (tail - &yv).unwrap().abs().unwrap().max_all().unwrap();
        assert_eq!(diff.to_scalar::<f32>().unwrap(), 0.0);
    }

    #[test]
    fn paper_shape_and_bad_input() {
        let x = Tensor::zeros((2, 1, 100, 16), candle_core::DType::F32, &Device::Cpu).unwrap();
        let d = Difference::new(4, TemporalPadding::Same);
        assert_eq!(d.forward(&x).unwrap().dims(), [2, 5, 100, 16]);
        let two = Tensor::zeros((1, 2, 100, 16), candle_core::DType::F32, &Device::Cpu).unwrap();
        assert!(d.forward(&two).is_err());
        let short = Tensor::zeros((1, 1, 4, 16), candle_core::DType::F32, &Device::Cpu).unwrap();
        assert!(d.forward(&short).is_err());
    }
}
