//! RNN, GRU and LSTM: stacked recurrent layers over the window's ticks, the
//! top layer's last hidden state through fully connected layers.
//!
//! GRU and LSTM are candle-nn's (`candle_nn::rnn`). candle-nn has no plain
//! recurrent layer, so [`TanhRnn`] is the Elman cell of PyTorch's `nn.RNN`
//! (h' = tanh(W_ih·x + b_ih + W_hh·h + b_hh)), written against the same
//! `RNN` trait and with the same initialisation as candle's cells.

use candle_core::{Result, Tensor};
use candle_nn::rnn::{GRUConfig, LSTMConfig, GRU, LSTM, RNN};
use candle_nn::{init, Init, VarBuilder};

use super::Mlp;

/// The recurrent cell of every layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cell {
    Tanh,
    Gru,
    Lstm,
}

impl Cell {
    /// Gate blocks of the cell's weight matrices (1, 3 or 4).
    pub fn gates(self) -> usize {
        match self {
            Cell::Tanh => 1,
            Cell::Gru => 3,
            Cell::Lstm => 4,
        }
    }

    fn prefix(self) -> &'static str {
        match self {
            Cell::Tanh => "rnn",
            Cell::Gru => "gru",
            Cell::Lstm => "lstm",
        }
    }
}

/// The Elman recurrent layer (tanh), tensors `weight_ih_l0`, `weight_hh_l0`,
/// `bias_ih_l0`, `bias_hh_l0` as PyTorch names them.
#[derive(Debug, Clone)]
pub struct TanhRnn {
    w_ih: Tensor,
    w_hh: Tensor,
    b_ih: Tensor,
    b_hh: Tensor,
    hidden: usize,
}

impl TanhRnn {
    pub fn new(input: usize, hidden: usize, vb: VarBuilder) -> Result<Self> {
        let w = init::DEFAULT_KAIMING_UNIFORM;
        Ok(TanhRnn {
            w_ih: vb.get_with_hints((hidden, input), "weight_ih_l0", w)?,
            w_hh: vb.get_with_hints((hidden, hidden), "weight_hh_l0", w)?,
            b_ih: vb.get_with_hints(hidden, "bias_ih_l0", Init::Const(0.))?,
            b_hh: vb.get_with_hints(hidden, "bias_hh_l0", Init::Const(0.))?,
            hidden,
        })
    }
}

impl RNN for TanhRnn {
    type State = Tensor;

    fn zero_state(&self, batch: usize) -> Result<Tensor> {
        Tensor::zeros((batch, self.hidden), self.w_hh.dtype(), self.w_hh.device())
    }

    fn step(&self, input: &Tensor, h: &Tensor) -> Result<Tensor> {
        let a = input.matmul(&self.w_ih.t()?)?.broadcast_add(&self.b_ih)?;
        let b = h.matmul(&self.w_hh.t()?)?.broadcast_add(&self.b_hh)?;
        (a + b)?.tanh()
    }

    fn states_to_tensor(&self, states: &[Tensor]) -> Result<Tensor> {
        Tensor::stack(states, 1)
    }
}

#[derive(Debug, Clone)]
enum Layer {
    Tanh(TanhRnn),
    Gru(GRU),
    Lstm(LSTM),
}

/// Hidden states of every tick, `[B, T, H]`.
fn sequence<R: RNN>(layer: &R, x: &Tensor, h: impl Fn(&R::State) -> Tensor) -> Result<Tensor> {
    let states: Vec<Tensor> = layer.seq(x)?.iter().map(h).collect();
    Tensor::stack(&states, 1)
}

impl Layer {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        match self {
            Layer::Tanh(l) => sequence(l, x, |s| s.clone()),
            Layer::Gru(l) => sequence(l, x, |s| s.h.clone()),
            Layer::Lstm(l) => sequence(l, x, |s| s.h.clone()),
        }
    }
}

/// Tensors `{rnn,gru,lstm}{1,2,..}.*` (one layer each) and `fc{1,2,..}.*`
/// under its `VarBuilder`.
#[derive(Debug, Clone)]
pub struct RecurrentNet {
    layers: Vec<Layer>,
    mlp: Mlp,
}

impl RecurrentNet {
    pub fn new(
        cell: Cell,
        input: usize,
        hidden: usize,
        layers: usize,
        fc: &[usize],
        classes: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        let mut built = Vec::with_capacity(layers);
        for i in 0..layers {
            let c_in = if i == 0 { input } else { hidden };
            let vb = vb.pp(format!("{}{}", cell.prefix(), i + 1));
            built.push(match cell {
                Cell::Tanh => Layer::Tanh(TanhRnn::new(c_in, hidden, vb)?),
                Cell::Gru => {
                    Layer::Gru(candle_nn::rnn::gru(c_in, hidden, GRUConfig::default(), vb)?)
                }
                Cell::Lstm => Layer::Lstm(candle_nn::rnn::lstm(
                    c_in,
                    hidden,
                    LSTMConfig::default(),
                    vb,
                )?),
            });
        }
        Ok(RecurrentNet {
            layers: built,
            mlp: Mlp::new(hidden, fc, classes, vb)?,
        })
    }

    /// `x`: `[B, T, N]`, one tick per step.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.contiguous()?;
        for layer in &self.layers {
            h = layer.forward(&h)?;
        }
        let t = h.dim(1)?;
        self.mlp.forward(&h.narrow(1, t - 1, 1)?.squeeze(1)?)
    }
}
