//! The STDGCN one column per tick: an exact incremental runner for models
//! with valid temporal padding.
//!
//! With valid padding every column of every stage depends only on samples
//! inside the window, so when the window slides by one sample every stage
//! slides by one column: a tick computes the newest column of each stage from
//! a ring of that stage's last inputs (the difference layer: the last D raw
//! samples; each gated convolution: its last K input columns; the residual
//! path: the newest input column, the one a valid convolution's output is
//! aligned with), and the head pools over a ring of its last columns. The
//! preprocessing is the batch one ([`super::ModelMeta::preprocess`]): yaw
//! relative to the window's first sample, then (x − mean)/std. That offset
//! changes every tick, but the network sees yaw only through its differences
//! (`yaw_level = false`: the level channel of the yaw node is zeroed), which
//! do not depend on it; so columns computed at earlier ticks stay valid.
//!
//! Plain f32 slices, the weights copied out of candle once, eval batch norm
//! folded into the preceding gated convolution's value half and the
//! residual path, every buffer allocated at construction: a step allocates
//! nothing.

use candle_core::Tensor;

use super::column_ring::ColumnRing;
use super::config::TemporalPadding;
use super::diagnoser::Diagnoser;
use super::gated_conv::GatedConv;
use super::output::Inference;
use super::stgcm::Stgcm;
use super::stream_error::StreamError;
use super::stream_kernel::{matmul_acc, Isa};
use crate::classes::N_CLASSES;
use crate::variables::{Sample, Var, N_VARS};

const N: usize = N_VARS;

/// The incremental runner. Feed it one sample per tick with [`Self::push`];
/// after `window` samples every push returns what [`Diagnoser::infer`] gives
/// for the last `window` samples.
#[derive(Debug, Clone)]
pub struct StreamingStdgcn {
    isa: Isa,
    window: usize,
    mean: [f32; N],
    std: [f32; N],
    /// See `ModelMeta::input_squash`.
    squash: Option<f32>,
    yaw_relative: bool,
    zero_yaw_level: bool,
    /// Yaw of the last `window` samples: the window's first one is the offset.
    yaw_history: ColumnRing,
    /// D of the difference layer, 0 without one.
    diff_order: usize,
    /// The last D raw samples (None without a difference layer).
    raw: Option<ColumnRing>,
    /// Scratch `[D + 1][N]`: the normalised last D + 1 samples, oldest
    /// first, then their differences.
    z: Vec<f32>,
    /// Where the zero indicator fires per node, with `config.stuck_zero`
    /// (see `ModelMeta::zero_levels`).
    zero_levels: Option<[f32; N]>,
    /// The newest input column of the first STGCM, `[C_in][N]`: orders
    /// 0..=D, then (with `stuck_zero`) the stuck and zero indicators, then
    /// (with `edge_mix`) the edge-mix channels.
    input: Vec<f32>,
    /// Channels of `input` the difference layer gives (the rest are the
    /// edge mix's).
    diff_channels: usize,
    edge_mix: Option<EdgeStage>,
    blocks: Vec<BlockStage>,
    head: HeadStage,
    samples: usize,
    class_logits: [f32; N_CLASSES],
    node_logits: [f32; N],
    has_output: bool,
}

impl StreamingStdgcn {
    /// A runner for `diagnoser`'s model, using the best kernel this CPU has.
    pub fn new(diagnoser: &Diagnoser) -> Result<Self, StreamError> {
        Self::with_isa(diagnoser, Isa::detect())
    }

    /// With a given kernel variant (an unsupported one runs the portable
    /// variant). Refuses same padding, and a model that sees yaw's level
    /// relative to the window.
    pub fn with_isa(diagnoser: &Diagnoser, isa: Isa) -> Result<Self, StreamError> {
        let meta = diagnoser.meta();
        let cfg = &meta.config;
        if cfg.temporal_padding != TemporalPadding::Valid {
            return Err(StreamError::NotValid(cfg.temporal_padding));
        }
        if cfg.yaw_level && meta.yaw_relative {
            return Err(StreamError::YawLevel);
        }
        let model = diagnoser.model();
        let a_hat = values(model.a_hat())?;
        let diff_order = model.difference().map_or(0, |d| d.order());
        let blocks = model
            .blocks()
            .iter()
            .map(|b| BlockStage::new(b, &a_hat))
            .collect::<Result<Vec<_>, _>>()?;
        let head = HeadStage::new(model.head(), cfg.time_at_head(), cfg.fc)?;
        Ok(StreamingStdgcn {
            isa: if isa.is_supported() {
                isa
            } else {
                Isa::Portable
            },
            window: cfg.window,
            mean: meta.norm_mean,
            std: meta.norm_std,
            squash: meta.input_squash,
            yaw_relative: meta.yaw_relative,
            zero_yaw_level: !cfg.yaw_level,
            yaw_history: ColumnRing::new(cfg.window, 1),
            diff_order,
            raw: (diff_order > 0).then(|| ColumnRing::new(diff_order, N)),
            z: vec![0.0; (diff_order + 1) * N],
            zero_levels: cfg.stuck_zero.then(|| meta.zero_levels()),
            input: vec![0.0; cfg.input_channels() * N],
            diff_channels: cfg.difference_channels(),
            edge_mix: model.edge_mix().map(EdgeStage::new).transpose()?,
            blocks,
            head,
            samples: 0,
            class_logits: [0.0; N_CLASSES],
            node_logits: [0.0; N],
            has_output: false,
        })
    }

    /// Samples per window: the first result comes with the `window()`-th push.
    pub fn window(&self) -> usize {
        self.window
    }

    /// Samples taken since construction or the last [`Self::reset`].
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The kernel variant in use.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Forgets every sample (after a gap in the data or a clock reset): the
    /// next result comes `window()` pushes later.
    pub fn reset(&mut self) {
        self.yaw_history.clear();
        if let Some(r) = &mut self.raw {
            r.clear();
        }
        for b in &mut self.blocks {
            b.clear();
        }
        self.head.clear();
        self.samples = 0;
        self.has_output = false;
    }

    /// Class and node logits of the last result (before the softmax), if any
    /// since the last reset.
    pub fn logits(&self) -> Option<(&[f32; N_CLASSES], &[f32; N])> {
        self.has_output
            .then_some((&self.class_logits, &self.node_logits))
    }

    /// Takes the next sample (raw SI values, node order). `None` until the
    /// window is full, then the diagnosis of the last `window()` samples.
    /// A non-finite value (raw, or after normalisation) is an error that
    /// leaves the runner as it was.
    pub fn push(&mut self, sample: &Sample) -> Result<Option<Inference>, StreamError> {
        let ready = self.input_column(sample)?;
        self.yaw_history.push(&[sample[Var::Yaw.index()]]);
        if let Some(r) = &mut self.raw {
            r.push(sample);
        }
        self.samples = self.samples.saturating_add(1);
        if !ready {
            return Ok(None);
        }
        let isa = self.isa;
        let mut column: &[f32] = &self.input;
        for block in &mut self.blocks {
            if !block.push(isa, column) {
                return Ok(None);
            }
            column = &block.out;
        }
        if !self
            .head
            .push(isa, column, &mut self.class_logits, &mut self.node_logits)
        {
            return Ok(None);
        }
        debug_assert_eq!(self.samples.min(self.window), self.window);
        self.has_output = true;
        Ok(Some(Inference {
            class_probs: softmax(&self.class_logits),
            var_probs: softmax(&self.node_logits),
        }))
    }

    /// Computes the first STGCM's newest input column into `self.input`
    /// (without changing any state): the normalised new sample, or the
    /// difference layer's orders 0..=D at the new sample. Ok(false) while the
    /// difference layer has fewer than D earlier samples.
    fn input_column(&mut self, sample: &Sample) -> Result<bool, StreamError> {
        let sample_no = self.samples;
        if let Some(k) = sample.iter().position(|x| !x.is_finite()) {
            return Err(StreamError::NonFinite {
                sample: sample_no,
                var: Var::ALL[k].name(),
                value: sample[k],
            });
        }
        let yaw = Var::Yaw.index();
        // The first sample of the window that ends with this one.
        let yaw0 = if !self.yaw_relative {
            0.0
        } else if self.yaw_history.is_empty() {
            sample[yaw]
        } else if self.yaw_history.is_full() {
            if self.window == 1 {
                sample[yaw]
            } else {
                self.yaw_history.column(1)[0]
            }
        } else {
            self.yaw_history.column(0)[0]
        };
        let (mean, std, squash) = (&self.mean, &self.std, self.squash);
        // Exactly the batch preprocessing, per value (ModelMeta::preprocess
        // and ModelMeta::squash).
        let normalise = |x: &Sample, k: usize| -> f32 {
            let shifted = if k == yaw { x[k] - yaw0 } else { x[k] };
            super::weights::squash(squash, k, (shifted - mean[k]) / std[k])
        };
        for k in 0..N {
            let z = normalise(sample, k);
            if !z.is_finite() {
                return Err(StreamError::NotNormalisable {
                    sample: sample_no,
                    var: Var::ALL[k].name(),
                    raw: sample[k],
                    value: z,
                });
            }
        }
        let d = self.diff_order;
        if let Some(raw) = &self.raw {
            if raw.len() < d {
                return Ok(false);
            }
        }
        match &self.raw {
            None => {
                for k in 0..N {
                    self.input[k] = normalise(sample, k);
                }
            }
            Some(raw) => difference_column(
                DiffScratch {
                    z: &mut self.z,
                    input: &mut self.input,
                    zero_levels: self.zero_levels.as_ref(),
                    order: d,
                },
                raw,
                sample,
                normalise,
            ),
        }
        if self.zero_yaw_level {
            self.input[yaw] = 0.0;
        }
        if let Some(e) = &self.edge_mix {
            let (diff, mixed) = self.input.split_at_mut(self.diff_channels * N);
            e.push(self.isa, diff, mixed);
        }
        if let Some(i) = self.input.iter().position(|v| !v.is_finite()) {
            let k = i % N;
            return Err(StreamError::NotNormalisable {
                sample: sample_no,
                var: Var::ALL[k].name(),
                raw: sample[k],
                value: self.input[i],
            });
        }
        Ok(true)
    }
}

/// What [`difference_column`] writes to.
struct DiffScratch<'a> {
    /// `[D + 1][N]` scratch.
    z: &'a mut [f32],
    /// The input column; its first difference-channel rows are written.
    input: &'a mut [f32],
    zero_levels: Option<&'a [f32; N]>,
    order: usize,
}

/// The difference layer's channels at the new sample (orders 0..=D, then
/// the indicators); `raw` holds the D samples before it.
fn difference_column(
    out: DiffScratch<'_>,
    raw: &ColumnRing,
    sample: &Sample,
    normalise: impl Fn(&Sample, usize) -> f32,
) {
    let DiffScratch {
        z,
        input,
        zero_levels,
        order: d,
    } = out;
    // z rows 0..=d: the normalised samples t − d ..= t (this window's
    // offset for all of them, as the batch forward has it).
    for i in 0..=d {
        for k in 0..N {
            z[i * N + k] = if i < d {
                let held: &Sample = raw.column(i).try_into().expect("N floats a column");
                normalise(held, k)
            } else {
                normalise(sample, k)
            };
        }
    }
    // Successive differences in place, as the batch layer computes them:
    // after pass k, rows k..=d hold Δᵏ; row d (the newest) is the output.
    for k in 0..=d {
        if k > 0 {
            for i in (k..=d).rev() {
                for n in 0..N {
                    z[i * N + n] -= z[(i - 1) * N + n];
                }
            }
        }
        input[k * N..(k + 1) * N].copy_from_slice(&z[d * N..(d + 1) * N]);
    }
    if let Some(levels) = zero_levels {
        // Exact comparisons, as the batch layer makes them: Δ¹ of the
        // newest sample is 0, the newest sample is the raw 0.
        let indicator = |on: bool| if on { 1.0 } else { 0.0 };
        for (k, &level) in levels.iter().enumerate() {
            input[(d + 1) * N + k] = indicator(input[N + k] == 0.0);
            input[(d + 2) * N + k] = indicator(input[k] == level);
        }
    }
}

/// The edge mix of one column: `[M·N] = b + [C·N] · (W ⊙ mask)`.
#[derive(Debug, Clone)]
struct EdgeStage {
    /// `[C·N][M·N]`, the mask applied.
    weight: Vec<f32>,
    bias: Vec<f32>,
}

impl EdgeStage {
    fn new(e: &super::edge_mix::EdgeMix) -> Result<Self, StreamError> {
        Ok(EdgeStage {
            weight: values(&e.masked_weight()?)?,
            bias: values(&e.bias)?,
        })
    }

    fn push(&self, isa: Isa, input: &[f32], out: &mut [f32]) {
        out.copy_from_slice(&self.bias);
        let cols = self.bias.len();
        matmul_acc(isa, out, input, &self.weight, 1, input.len(), cols);
    }
}

/// A gated temporal convolution over a ring of its last K input columns:
/// one output column per input column once the ring is full.
#[derive(Debug, Clone)]
struct GluStage {
    inputs: ColumnRing,
    /// `[2·C_out][K][C_in]` (time-major, matching the ring's layout); the
    /// value half pre-multiplied by the following batch norm's scale, if any.
    weight: Vec<f32>,
    /// `[2·C_out][N]`, the value half scaled like the weight.
    bias: Vec<f32>,
    c_in: usize,
    c_out: usize,
    kernel: usize,
    /// Pre-activations `[2·C_out][N]`.
    pre: Vec<f32>,
}

impl GluStage {
    fn new(conv: &GatedConv, value_scale: Option<&[f32]>) -> Result<Self, StreamError> {
        let (c_in, c_out, kernel) = (conv.in_channels(), conv.out_channels(), conv.kernel());
        let stored = values(conv.weight())?; // [2·C_out][C_in][K]
                                             // [2·C_out][N]: a shared bias repeated over the nodes.
        let mut bias = values(conv.bias())?;
        if conv.bias().rank() == 1 {
            bias = bias
                .iter()
                .flat_map(|&b| std::iter::repeat_n(b, N))
                .collect();
        }
        let mut weight = vec![0.0; stored.len()];
        for o in 0..2 * c_out {
            let s = match value_scale {
                Some(scale) if o < c_out => scale[o],
                _ => 1.0,
            };
            for c in 0..c_in {
                for k in 0..kernel {
                    weight[(o * kernel + k) * c_in + c] = s * stored[(o * c_in + c) * kernel + k];
                }
            }
            bias[o * N..][..N].iter_mut().for_each(|b| *b *= s);
        }
        Ok(GluStage {
            inputs: ColumnRing::new(kernel, c_in * N),
            weight,
            bias,
            c_in,
            c_out,
            kernel,
            pre: vec![0.0; 2 * c_out * N],
        })
    }

    /// Takes an input column `[C_in][N]`; once K are held, writes the newest
    /// output column `[C_out][N]` to `out` and returns true.
    fn push(&mut self, isa: Isa, input: &[f32], out: &mut [f32]) -> bool {
        self.inputs.push(input);
        if !self.inputs.is_full() {
            return false;
        }
        self.pre.copy_from_slice(&self.bias);
        let depth = self.kernel * self.c_in;
        matmul_acc(
            isa,
            &mut self.pre,
            &self.weight,
            self.inputs.columns(),
            2 * self.c_out,
            depth,
            N,
        );
        let (value, gate) = self.pre.split_at(self.c_out * N);
        for ((o, v), g) in out.iter_mut().zip(value).zip(gate) {
            *o = v * sigmoid(*g);
        }
        true
    }

    fn clear(&mut self) {
        self.inputs.clear();
    }
}

/// One STGCM: y = BN(G2(GC(G1(x))) + R(x)), BN folded into G2 and R.
#[derive(Debug, Clone)]
struct BlockStage {
    temporal1: GluStage,
    /// Θ `[C_out][C_out]`, b, Â `[N][N]`.
    graph_w: Vec<f32>,
    graph_b: Vec<f32>,
    a_hat: Vec<f32>,
    temporal2: GluStage,
    residual: Residual,
    c_out: usize,
    /// Scratch `[C_out][N]`: G1's column, then x·Â.
    h1: Vec<f32>,
    spread: Vec<f32>,
    graph_out: Vec<f32>,
    /// The block's newest output column `[C_out][N]`.
    out: Vec<f32>,
}

/// The residual path with the batch norm folded in: BN(h + r) = s·h + (s·r + β').
#[derive(Debug, Clone)]
enum Residual {
    /// 1×1 projection: weight `[C_out][C_in]`·s, bias s·b + shift.
    Project { weight: Vec<f32>, bias: Vec<f32> },
    /// Same channel count: s·x + shift.
    Identity { scale: Vec<f32>, shift: Vec<f32> },
}

impl BlockStage {
    fn new(block: &Stgcm, a_hat: &[f32]) -> Result<Self, StreamError> {
        let (scale, shift) = block.bn_scale_shift()?;
        let (scale, shift) = (values(&scale)?, values(&shift)?);
        let c_in = block.in_channels();
        let c_out = block.out_channels();
        let residual = match &block.residual {
            Some(p) => {
                let w = values(&p.weight)?;
                let b = values(&p.bias)?;
                Residual::Project {
                    weight: (0..c_out * c_in).map(|i| scale[i / c_in] * w[i]).collect(),
                    bias: (0..c_out).map(|o| scale[o] * b[o] + shift[o]).collect(),
                }
            }
            None => Residual::Identity {
                scale: scale.clone(),
                shift,
            },
        };
        Ok(BlockStage {
            temporal1: GluStage::new(&block.temporal1, None)?,
            graph_w: values(&block.graph.weight)?,
            graph_b: values(&block.graph.bias)?,
            a_hat: a_hat.to_vec(),
            temporal2: GluStage::new(&block.temporal2, Some(&scale))?,
            residual,
            c_out,
            h1: vec![0.0; c_out * N],
            spread: vec![0.0; c_out * N],
            graph_out: vec![0.0; c_out * N],
            out: vec![0.0; c_out * N],
        })
    }

    /// Takes an input column `[C_in][N]`; true when `self.out` holds the
    /// block's column for it.
    fn push(&mut self, isa: Isa, input: &[f32]) -> bool {
        let c = self.c_out;
        if !self.temporal1.push(isa, input, &mut self.h1) {
            return false;
        }
        // Graph convolution of the new column: Θ·(h Â) + b.
        self.spread.fill(0.0);
        matmul_acc(isa, &mut self.spread, &self.h1, &self.a_hat, c, N, N);
        for (row, &b) in self.graph_out.chunks_exact_mut(N).zip(&self.graph_b) {
            row.fill(b);
        }
        matmul_acc(
            isa,
            &mut self.graph_out,
            &self.graph_w,
            &self.spread,
            c,
            c,
            N,
        );
        if !self.temporal2.push(isa, &self.graph_out, &mut self.out) {
            return false;
        }
        // The residual of the input column this output is aligned with: the
        // newest (a valid convolution's output sits at its last input).
        match &self.residual {
            Residual::Project { weight, bias } => {
                let c_in = self.temporal1.c_in;
                matmul_acc(isa, &mut self.out, weight, input, c, c_in, N);
                for (row, &b) in self.out.chunks_exact_mut(N).zip(bias) {
                    row.iter_mut().for_each(|v| *v += b);
                }
            }
            Residual::Identity { scale, shift } => {
                for (o, (row, x)) in self
                    .out
                    .chunks_exact_mut(N)
                    .zip(input.chunks_exact(N))
                    .enumerate()
                {
                    for (v, x) in row.iter_mut().zip(x) {
                        *v += scale[o] * x + shift[o];
                    }
                }
            }
        }
        true
    }

    fn clear(&mut self) {
        self.temporal1.clear();
        self.temporal2.clear();
    }
}

/// The head: gated conv, mean over the columns in the window, both heads.
#[derive(Debug, Clone)]
struct HeadStage {
    temporal: GluStage,
    column: Vec<f32>,
    /// The head convolution's columns in the window (time_at_head of them).
    pooled_columns: ColumnRing,
    /// Their mean `[head_channels][N]`, recomputed from the ring every tick
    /// (no running sum, so no drift).
    pooled: Vec<f32>,
    /// FC1 transposed `[head_channels·N][fc]`, bias, hidden `[fc]`.
    fc1_t: Vec<f32>,
    fc1_b: Vec<f32>,
    hidden: Vec<f32>,
    /// FC2 transposed `[fc][classes]`, bias.
    fc2_t: Vec<f32>,
    fc2_b: Vec<f32>,
    /// The per-node linear: weight `[head_channels]`, bias.
    node_w: Vec<f32>,
    node_b: f32,
}

impl HeadStage {
    fn new(head: &super::head::Head, columns: usize, fc: usize) -> Result<Self, StreamError> {
        let hc = head.temporal.out_channels();
        let transposed =
            |w: &Tensor| -> Result<Vec<f32>, StreamError> { values(&w.t()?.contiguous()?) };
        let bias = |l: &candle_nn::Linear| -> Result<Vec<f32>, StreamError> {
            match l.bias() {
                Some(b) => values(b),
                None => Ok(vec![0.0; l.weight().dims()[0]]),
            }
        };
        let node_b = bias(&head.node)?;
        Ok(HeadStage {
            temporal: GluStage::new(&head.temporal, None)?,
            column: vec![0.0; hc * N],
            pooled_columns: ColumnRing::new(columns, hc * N),
            pooled: vec![0.0; hc * N],
            fc1_t: transposed(head.fc1.weight())?,
            fc1_b: bias(&head.fc1)?,
            hidden: vec![0.0; fc],
            fc2_t: transposed(head.fc2.weight())?,
            fc2_b: bias(&head.fc2)?,
            node_w: values(head.node.weight())?,
            node_b: node_b.first().copied().unwrap_or(0.0),
        })
    }

    /// Takes the last block's column; true when the logits are written.
    fn push(
        &mut self,
        isa: Isa,
        input: &[f32],
        class_logits: &mut [f32; N_CLASSES],
        node_logits: &mut [f32; N],
    ) -> bool {
        if !self.temporal.push(isa, input, &mut self.column) {
            return false;
        }
        self.pooled_columns.push(&self.column);
        if !self.pooled_columns.is_full() {
            return false;
        }
        let width = self.column.len();
        self.pooled.fill(0.0);
        for t in self.pooled_columns.columns().chunks_exact(width) {
            for (p, v) in self.pooled.iter_mut().zip(t) {
                *p += v;
            }
        }
        let inv = 1.0 / self.pooled_columns.capacity() as f32;
        self.pooled.iter_mut().for_each(|p| *p *= inv);

        let fc = self.hidden.len();
        self.hidden.copy_from_slice(&self.fc1_b);
        matmul_acc(
            isa,
            &mut self.hidden,
            &self.pooled,
            &self.fc1_t,
            1,
            width,
            fc,
        );
        self.hidden.iter_mut().for_each(|h| *h = h.max(0.0));
        class_logits.copy_from_slice(&self.fc2_b);
        matmul_acc(
            isa,
            class_logits,
            &self.hidden,
            &self.fc2_t,
            1,
            fc,
            N_CLASSES,
        );
        node_logits.fill(self.node_b);
        let hc = self.node_w.len();
        matmul_acc(isa, node_logits, &self.node_w, &self.pooled, 1, hc, N);
        true
    }

    fn clear(&mut self) {
        self.temporal.clear();
        self.pooled_columns.clear();
    }
}

fn values(t: &Tensor) -> Result<Vec<f32>, StreamError> {
    Ok(t.flatten_all()?.to_vec1::<f32>()?)
}

/// As candle's: 1 / (1 + e^−x).
fn sigmoid(x: f32) -> f32 {
    1.0 / ((-x).exp() + 1.0)
}

fn softmax<const K: usize>(logits: &[f32; K]) -> [f32; K] {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut p = logits.map(|l| (l - max).exp());
    let sum: f32 = p.iter().sum();
    p.iter_mut().for_each(|v| *v /= sum);
    p
}
