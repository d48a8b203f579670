//! The gated temporal convolution as one candle op with its own backward:
//! im2col of one window at a time into a reused buffer, one GEMM for both
//! GLU halves, bias and GLU in a single pass.
//!
//! Composed of candle ops the same layer costs an im2col matrix for the
//! whole batch (77 MB at batch 32 in the widest layer, handed to mmap and
//! faulted in on every step), a broadcast matmul whose backward builds one
//! weight gradient per window before summing them, and five element-wise
//! passes for bias, narrow, sigmoid and product, each with its own backward.
//! Here the forward keeps the GLU's value and gate activation for the
//! backward, which computes the pre-activation gradient in one pass and
//! accumulates the weight gradient in the GEMM itself.

use std::sync::Mutex;

use candle_core::{bail, CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};

use super::fused_support::{f32_slice, gemm, with_f32, Mat};

/// Shapes of one gated convolution.
#[derive(Debug, Clone, Copy)]
struct Dims {
    batch: usize,
    c_in: usize,
    c_out: usize,
    kernel: usize,
    /// Zeros before the first column (same padding), 0 (valid).
    pad: usize,
    t_in: usize,
    t_out: usize,
    nodes: usize,
}

impl Dims {
    /// Output columns of one window (time × nodes).
    fn cols(&self) -> usize {
        self.t_out * self.nodes
    }

    /// Rows of the im2col matrix (input channel × kernel tap).
    fn taps(&self) -> usize {
        self.c_in * self.kernel
    }

    fn x_len(&self) -> usize {
        self.c_in * self.t_in * self.nodes
    }

    /// For output column t and tap k the input column is t + k − pad; the
    /// output columns `lo..hi` of tap k read inside the window.
    fn inside(&self, k: usize) -> (usize, usize) {
        let lo = self.pad.saturating_sub(k).min(self.t_out);
        let hi = (self.t_in + self.pad)
            .saturating_sub(k)
            .clamp(lo, self.t_out);
        (lo, hi)
    }
}

/// `cols[(c·K + k)·L + t·N + n] = x[c, t + k − pad, n]`, zero outside the
/// window; `x` is one window `[C_in, T, N]`.
fn im2col(d: &Dims, x: &[f32], cols: &mut [f32]) {
    let (n, l) = (d.nodes, d.cols());
    for c in 0..d.c_in {
        let xc = &x[c * d.t_in * n..][..d.t_in * n];
        for k in 0..d.kernel {
            let row = &mut cols[(c * d.kernel + k) * l..][..l];
            let (lo, hi) = d.inside(k);
            row[..lo * n].fill(0.0);
            row[hi * n..].fill(0.0);
            let src = (lo + k - d.pad) * n;
            row[lo * n..hi * n].copy_from_slice(&xc[src..src + (hi - lo) * n]);
        }
    }
}

/// The adjoint of [`im2col`]: adds every entry of `cols` to the input
/// position it was read from.
fn col2im_add(d: &Dims, cols: &[f32], dx: &mut [f32]) {
    let (n, l) = (d.nodes, d.cols());
    for c in 0..d.c_in {
        let dxc = &mut dx[c * d.t_in * n..][..d.t_in * n];
        for k in 0..d.kernel {
            let row = &cols[(c * d.kernel + k) * l..][..l];
            let (lo, hi) = d.inside(k);
            let dst = (lo + k - d.pad) * n;
            for (o, i) in dxc[dst..dst + (hi - lo) * n]
                .iter_mut()
                .zip(&row[lo * n..hi * n])
            {
                *o += i;
            }
        }
    }
}

/// A bias `[rows]` (shared by the nodes) or `[rows, nodes]` as `[rows, nodes]`.
fn per_node(bias: &[f32], rows: usize, nodes: usize) -> std::borrow::Cow<'_, [f32]> {
    if bias.len() == rows * nodes {
        bias.into()
    } else {
        bias.iter()
            .flat_map(|&b| std::iter::repeat_n(b, nodes))
            .collect::<Vec<_>>()
            .into()
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// The op: (x `[B, C_in, T, N]`, weight `[2·C_out, C_in, K]`, bias
/// `[2·C_out]` or `[2·C_out, N]`) → `[B, C_out, T', N]`. One instance per call: it keeps that
/// call's GLU activations for the backward.
struct GatedConvOp {
    c_out: usize,
    kernel: usize,
    pad: usize,
    t_out: usize,
    /// Per window `[2·C_out, L]`: the value half (bias added), then σ of the gate.
    saved: Mutex<Vec<f32>>,
}

impl GatedConvOp {
    fn dims(&self, x: &[usize]) -> Result<Dims> {
        let &[batch, c_in, t_in, nodes] = x else {
            bail!("fused gated convolution: input must be [B, C, T, N], got {x:?}");
        };
        Ok(Dims {
            batch,
            c_in,
            c_out: self.c_out,
            kernel: self.kernel,
            pad: self.pad,
            t_in,
            t_out: self.t_out,
            nodes,
        })
    }
}

impl CustomOp3 for GatedConvOp {
    fn name(&self) -> &'static str {
        "fused-gated-conv"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let d = self.dims(l1.dims())?;
        let x = f32_slice(s1, l1, "gated convolution input")?;
        let w = f32_slice(s2, l2, "gated convolution weight")?;
        let bias = f32_slice(s3, l3, "gated convolution bias")?;
        let (co, l, taps) = (d.c_out, d.cols(), d.taps());
        let n = d.nodes;
        if w.len() != 2 * co * taps || (bias.len() != 2 * co && bias.len() != 2 * co * n) {
            bail!(
                "fused gated convolution: weight {:?} / bias {:?} do not match {d:?}",
                l2.dims(),
                l3.dims()
            );
        }
        let bias = per_node(bias, 2 * co, n);
        let mut saved = vec![0f32; d.batch * 2 * co * l];
        let mut y = vec![0f32; d.batch * co * l];
        let mut cols = vec![0f32; taps * l];
        let w_mat = Mat {
            data: w,
            rows: 2 * co,
            cols: taps,
            rs: taps,
            cs: 1,
        };
        for b in 0..d.batch {
            im2col(&d, &x[b * d.x_len()..][..d.x_len()], &mut cols);
            let pre = &mut saved[b * 2 * co * l..][..2 * co * l];
            let cols_mat = Mat {
                data: &cols,
                rows: taps,
                cols: l,
                rs: l,
                cs: 1,
            };
            gemm(pre, l, 1, false, w_mat, cols_mat);
            let (value, gate) = pre.split_at_mut(co * l);
            let yb = &mut y[b * co * l..][..co * l];
            for o in 0..co {
                let (bv, bg) = (&bias[o * n..][..n], &bias[(co + o) * n..][..n]);
                // One time column (N nodes) at a time: column t·N + i is node i.
                let columns = value[o * l..][..l]
                    .chunks_exact_mut(n)
                    .zip(gate[o * l..][..l].chunks_exact_mut(n))
                    .zip(yb[o * l..][..l].chunks_exact_mut(n));
                for ((vc, gc), oc) in columns {
                    let nodes = vc.iter_mut().zip(gc).zip(oc).zip(bv.iter().zip(bg));
                    for (((v, g), out), (bv, bg)) in nodes {
                        *v += bv;
                        *g = sigmoid(*g + bg);
                        *out = *v * *g;
                    }
                }
            }
        }
        *self.saved.lock().expect("gated convolution activations") = saved;
        Ok((
            CpuStorage::F32(y),
            Shape::from((d.batch, co, d.t_out, d.nodes)),
        ))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        bias: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let d = self.dims(x.dims())?;
        let (co, l, taps) = (d.c_out, d.cols(), d.taps());
        let grad = grad.contiguous()?;
        let want_dx = x.track_op();
        let saved = self.saved.lock().expect("gated convolution activations");
        let mut dw = vec![0f32; 2 * co * taps];
        let n = d.nodes;
        // Per node; summed over the nodes at the end for a shared bias.
        let mut db = vec![0f32; 2 * co * n];
        let mut dx = if want_dx {
            vec![0f32; d.batch * d.x_len()]
        } else {
            Vec::new()
        };
        let mut dpre = vec![0f32; 2 * co * l];
        let mut cols = vec![0f32; taps * l];
        with_f32(&grad, "gated convolution output gradient", |dy| {
            with_f32(x, "gated convolution input", |x| {
                with_f32(w, "gated convolution weight", |w| {
                    for b in 0..d.batch {
                        let act = &saved[b * 2 * co * l..][..2 * co * l];
                        let (value, gate) = act.split_at(co * l);
                        let dyb = &dy[b * co * l..][..co * l];
                        let (dv, dg) = dpre.split_at_mut(co * l);
                        let (dbv, dbg) = db.split_at_mut(co * n);
                        for o in 0..co {
                            let (dbv, dbg) = (&mut dbv[o * n..][..n], &mut dbg[o * n..][..n]);
                            // One time column (N nodes) at a time, as in the forward.
                            let columns = dyb[o * l..][..l]
                                .chunks_exact(n)
                                .zip(value[o * l..][..l].chunks_exact(n))
                                .zip(gate[o * l..][..l].chunks_exact(n))
                                .zip(
                                    dv[o * l..][..l]
                                        .chunks_exact_mut(n)
                                        .zip(dg[o * l..][..l].chunks_exact_mut(n)),
                                );
                            for (((gc, ac), sc), (dvc, dgc)) in columns {
                                let nodes = gc
                                    .iter()
                                    .zip(ac)
                                    .zip(sc)
                                    .zip(dvc.iter_mut().zip(dgc))
                                    .zip(dbv.iter_mut().zip(dbg.iter_mut()));
                                for ((((&g, &a), &s), (dvo, dgo)), (bv, bg)) in nodes {
                                    *dvo = g * s;
                                    *dgo = g * a * s * (1.0 - s);
                                    *bv += *dvo;
                                    *bg += *dgo;
                                }
                            }
                        }
                        let xb = &x[b * d.x_len()..][..d.x_len()];
                        im2col(&d, xb, &mut cols);
                        let dpre_mat = Mat {
                            data: &dpre,
                            rows: 2 * co,
                            cols: l,
                            rs: l,
                            cs: 1,
                        };
                        // dW += dpre · colsᵀ
                        let cols_t = Mat {
                            data: &cols,
                            rows: l,
                            cols: taps,
                            rs: 1,
                            cs: l,
                        };
                        gemm(&mut dw, taps, 1, b > 0, dpre_mat, cols_t);
                        if want_dx {
                            // dcols = Wᵀ · dpre, then back to the input positions.
                            let w_t = Mat {
                                data: w,
                                rows: taps,
                                cols: 2 * co,
                                rs: 1,
                                cs: taps,
                            };
                            gemm(&mut cols, l, 1, false, w_t, dpre_mat);
                            col2im_add(&d, &cols, &mut dx[b * d.x_len()..][..d.x_len()]);
                        }
                    }
                })
            })
        })???;
        let dev = x.device();
        let dx = if want_dx {
            Some(Tensor::from_vec(dx, x.shape(), dev)?)
        } else {
            None
        };
        Ok((
            dx,
            Some(Tensor::from_vec(dw, w.shape(), dev)?),
            Some(if bias.rank() == 1 {
                let shared = db.chunks_exact(n).map(|r| r.iter().sum()).collect();
                Tensor::from_vec::<_, f32>(shared, bias.shape(), dev)?
            } else {
                Tensor::from_vec(db, bias.shape(), dev)?
            }),
        ))
    }
}

/// `y = (K1 ∗ x + b1) ⊙ σ(K2 ∗ x + b2)` of `x` `[B, C_in, T, N]` (f32, CPU)
/// with `weight` `[2·C_out, C_in, K]` and `bias` `[2·C_out]` (or `[2·C_out, N]`, per node), `pad` zeros
/// before the window (and `K − 1 − pad` after it when `t_out == T`).
pub(crate) fn gated_conv(
    x: &Tensor,
    weight: &Tensor,
    bias: &Tensor,
    pad: usize,
    t_out: usize,
) -> Result<Tensor> {
    let (two_co, _, kernel) = weight.dims3()?;
    let op = GatedConvOp {
        c_out: two_co / 2,
        kernel,
        pad,
        t_out,
        saved: Mutex::new(Vec::new()),
    };
    x.contiguous()?
        .apply_op3(&weight.contiguous()?, &bias.contiguous()?, op)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::gated_conv::GatedConv;
    use crate::model::TemporalPadding;
    use candle_core::{DType, Device, Var};
    use candle_nn::{Module, VarBuilder, VarMap};

    use crate::model::test_support::{assert_gradient_matches, max_diff};

    fn max_abs(a: &Tensor) -> f32 {
        a.abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    }

    /// A layer with random non-zero biases, an input that is a variable,
    /// and a random projection `r` of the output (the loss is Σ y·r).
    /// `per_node`: biases `[8, 6]` (one per node) instead of `[8]`.
    fn setup(padding: TemporalPadding, per_node: bool) -> (VarMap, GatedConv, Var, Tensor) {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let conv = GatedConv::with_node_bias(
            3,
            4,
            5,
            padding,
            per_node.then_some(6),
            VarBuilder::from_varmap(&vm, DType::F32, &dev),
        )
        .unwrap();
        vm.data().lock().unwrap()["bias"]
            .set(&Tensor::randn(0f32, 0.5, conv.bias.shape(), &dev).unwrap())
            .unwrap();
        let x = Var::randn(0f32, 1., (2, 3, 12, 6), &dev).unwrap();
        let t_out = 12 - conv.shrink();
        let r = Tensor::randn(0f32, 1., (2, 4, t_out, 6), &dev).unwrap();
        (vm, conv, x, r)
    }

    fn loss(y: &Tensor, r: &Tensor) -> Tensor {
        (y * r).unwrap().sum_all().unwrap()
    }

    fn forward_and_gradients(padding: TemporalPadding, per_node: bool) {
        let (_vm, conv, x, r) = setup(padding, per_node);
        let fused = conv.forward(&x).unwrap();
        let unfused = conv.forward_unfused(&x).unwrap();
        assert_eq!(fused.dims(), unfused.dims());
        assert!(max_diff(&fused, &unfused) < 1e-5, "{padding:?} forward");
        let gf = loss(&fused, &r).backward().unwrap();
        let gu = loss(&unfused, &r).backward().unwrap();
        for (name, t) in [
            ("x", x.as_tensor()),
            ("weight", &conv.weight),
            ("bias", &conv.bias),
        ] {
            let (a, b) = (gf.get(t).unwrap(), gu.get(t).unwrap());
            assert_eq!(a.dims(), t.dims(), "{name}");
            let tol = 1e-5 * max_abs(b).max(1.0);
            assert!(
                max_diff(a, b) < tol,
                "{padding:?} d{name}: {}",
                max_diff(a, b)
            );
        }
    }

    #[test]
    fn matches_the_candle_composition_and_its_gradients_same() {
        forward_and_gradients(TemporalPadding::Same, false);
    }

    #[test]
    fn per_node_biases_match_the_candle_composition_and_its_gradients() {
        forward_and_gradients(TemporalPadding::Same, true);
        forward_and_gradients(TemporalPadding::Valid, true);
    }

    #[test]
    fn matches_the_candle_composition_and_its_gradients_valid() {
        forward_and_gradients(TemporalPadding::Valid, false);
    }

    /// Central differences of the unfused layer's loss against the fused
    /// backward, at a few coordinates of every input.
    #[test]
    fn backward_matches_finite_differences() {
        for (padding, per_node) in [
            (TemporalPadding::Same, false),
            (TemporalPadding::Valid, false),
            (TemporalPadding::Valid, true),
        ] {
            let (_vm, conv, x, r) = setup(padding, per_node);
            let grads = loss(&conv.forward(&x).unwrap(), &r).backward().unwrap();
            let cases: [(&str, &Tensor, &[usize]); 3] = [
                ("x", x.as_tensor(), &[0, 7, 40, 143]),
                ("weight", &conv.weight, &[0, 17, 59, 119]),
                ("bias", &conv.bias, &[0, 3, 4, 7]),
            ];
            for (name, t, coords) in cases {
                let what = format!("{padding:?} d{name}");
                assert_gradient_matches(&what, t, grads.get(t).unwrap(), coords, |moved| {
                    let y = match name {
                        "x" => conv.forward_unfused(&moved),
                        "weight" => GatedConv {
                            weight: moved,
                            ..conv.clone()
                        }
                        .forward_unfused(&x),
                        _ => GatedConv {
                            bias: moved,
                            ..conv.clone()
                        }
                        .forward_unfused(&x),
                    };
                    loss(&y.unwrap(), &r).to_scalar::<f32>().unwrap()
                });
            }
        }
    }

    #[test]
    fn input_without_gradient_gets_none() {
        let (_vm, conv, x, r) = setup(TemporalPadding::Valid, false);
        let plain = x.as_tensor().detach();
        let grads = loss(&conv.forward(&plain).unwrap(), &r).backward().unwrap();
        assert!(grads.get(&plain).is_none());
        assert!(grads.get(&conv.weight).is_some());
    }
}
