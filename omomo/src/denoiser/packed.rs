//! The denoiser's forward pass for sampling, on weights packed once for
//! [`crate::matmul`]: the same network as [`Denoiser::forward_encoded`],
//! layer for layer, computed on plain `f32` buffers.
//!
//! Why: sampling calls the network 20–2000 times per window with the same
//! weights, and burn-flex spends most of each call in matrix products at
//! ~45 GFLOP/s; the packed kernels run them at ~160 GFLOP/s on the same two
//! cores. Training keeps using the burn module (autodiff); this path has no
//! gradients and no dropout. Parity with the burn forward is tested
//! (`packed_forward_matches_burn`), and through it with PyTorch.
//!
//! Fused where the reference's order of operations allows it: q, k and v
//! are one product (their weights side by side); the softmax temperature is
//! applied inside the softmax. The step token still comes from burn's
//! `time_mlp` (a `[B, 64]` input: nothing to gain).

use burn::prelude::*;
use rayon::prelude::*;

use super::{Denoiser, StepMlp};
use crate::matmul::{PackedMatrix, matmul};

/// A tensor of the module could not be read as `f32`.
#[derive(Debug, thiserror::Error)]
#[error("cannot read denoiser tensor {name}: {message}")]
pub struct PackError {
    /// Which tensor.
    pub name: String,
    /// Why.
    pub message: String,
}

fn values<const D: usize>(name: &str, tensor: Tensor<D>) -> Result<Vec<f32>, PackError> {
    tensor
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .map_err(|e| PackError {
            name: name.to_string(),
            message: format!("{e:?}"),
        })
}

fn pack_linear(name: &str, linear: &burn::nn::Linear) -> Result<PackedMatrix, PackError> {
    let [k, n] = linear.weight.dims();
    let weight = values(name, linear.weight.val())?;
    let packed = PackedMatrix::row_major(&weight, k, n);
    Ok(match &linear.bias {
        Some(bias) => packed.with_bias(&values(name, bias.val())?),
        None => packed,
    })
}

/// Several linear layers on one input, their outputs side by side.
fn pack_side_by_side(name: &str, linears: &[&burn::nn::Linear]) -> Result<PackedMatrix, PackError> {
    let k = linears[0].weight.dims()[0];
    let widths: Vec<usize> = linears.iter().map(|l| l.weight.dims()[1]).collect();
    let n: usize = widths.iter().sum();
    let mut weight = vec![0f32; k * n];
    let mut bias = vec![0f32; n];
    let mut col = 0;
    for (linear, &w) in linears.iter().zip(&widths) {
        let part = values(name, linear.weight.val())?;
        for row in 0..k {
            weight[row * n + col..row * n + col + w].copy_from_slice(&part[row * w..(row + 1) * w]);
        }
        if let Some(b) = &linear.bias {
            bias[col..col + w].copy_from_slice(&values(name, b.val())?);
        }
        col += w;
    }
    Ok(PackedMatrix::row_major(&weight, k, n).with_bias(&bias))
}

#[derive(Debug, Clone)]
struct Norm {
    gamma: Vec<f32>,
    beta: Vec<f32>,
    eps: f32,
}

impl Norm {
    fn new(name: &str, norm: &burn::nn::LayerNorm, eps: f64) -> Result<Self, PackError> {
        let gamma = values(name, norm.gamma.val())?;
        let beta = match &norm.beta {
            Some(b) => values(name, b.val())?,
            None => vec![0.0; gamma.len()],
        };
        Ok(Self {
            gamma,
            beta,
            eps: eps as f32,
        })
    }

    /// `x = LayerNorm(x + residual) · mask` per row of width D.
    fn residual_in_place(&self, x: &mut [f32], residual: &[f32], mask: Option<&[f32]>) {
        let d = self.gamma.len();
        x.par_chunks_mut(d)
            .zip(residual.par_chunks(d))
            .enumerate()
            .for_each(|(row, (x, r))| {
                for (v, r) in x.iter_mut().zip(r) {
                    *v += r;
                }
                let mean = lane_sum(x, |v| v) / d as f32;
                let var = lane_sum(x, |v| (v - mean) * (v - mean)) / d as f32;
                let inv = 1.0 / (var + self.eps).sqrt();
                let m = mask.map_or(1.0, |m| m[row]);
                for ((v, g), b) in x.iter_mut().zip(&self.gamma).zip(&self.beta) {
                    *v = ((*v - mean) * inv * g + b) * m;
                }
            });
    }
}

/// `Σ f(x_i)` with 16 independent partial sums: a plain `iter().sum()`
/// is one dependent chain of adds (f32 addition does not reassociate), which
/// the compiler cannot vectorise; the partial sums can be.
fn lane_sum(x: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let mut lanes = [0f32; 16];
    let chunks = x.chunks_exact(16);
    let tail: f32 = chunks.remainder().iter().map(|v| f(*v)).sum();
    for chunk in chunks {
        for (l, v) in lanes.iter_mut().zip(chunk) {
            *l += f(*v);
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// `e^x` for `x ≤ 0` (softmax after subtracting the row maximum), to a
/// few ulp: `e^x = 2^n · e^r` with `n = round(x / ln 2)`, `|r| ≤ ln 2 / 2`,
/// `e^r` by its degree-6 Taylor polynomial (relative error < 3e-7),
/// `2^n` built in the exponent bits. Inputs below −87 are clamped to −87
/// (`e^−87` ≈ 1.6e-38, the edge of f32's normal range, so `2^n` stays a
/// normal number; next to the row maximum's `e^0 = 1` the softmax cannot
/// tell it from 0). Branch-free, so the softmax loop vectorises, unlike a
/// call to libm's `expf` per score.
fn exp_nonpositive(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    let x = x.max(-87.0);
    // Round to nearest by adding and removing 1.5 · 2^23 (no libm call,
    // which `round` would be on baseline x86-64).
    const ROUNDER: f32 = 12_582_912.0;
    let n = (x * std::f32::consts::LOG2_E + ROUNDER) - ROUNDER;
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    // n ∈ [−126, 0]: 2^n is a normal f32 with biased exponent n + 127.
    let scale = f32::from_bits(((n as i32 + 127) as u32) << 23);
    p * scale
}

#[derive(Debug, Clone)]
struct Layer {
    qkv: PackedMatrix,
    fc: PackedMatrix,
    attention_norm: Norm,
    w_1: PackedMatrix,
    w_2: PackedMatrix,
    ffn_norm: Norm,
}

/// A [`Denoiser`] ready for sampling: weights packed for the matrix
/// kernels. Build it once per loaded model ([`PackedDenoiser::new`]).
#[derive(Debug, Clone)]
pub struct PackedDenoiser {
    time_mlp: StepMlp,
    start_conv: PackedMatrix,
    /// Rows 0..=max_timesteps of the sinusoid table, `D` wide.
    positions: Vec<f32>,
    layers: Vec<Layer>,
    linear_out: PackedMatrix,
    d_model: usize,
    n_heads: usize,
    d_k: usize,
    d_v: usize,
}

impl PackedDenoiser {
    /// Packs `model`; `layer_norm_eps` is its config's (burn keeps it private).
    pub fn new(model: &Denoiser, layer_norm_eps: f64) -> Result<Self, PackError> {
        let [rows, d_model] = model.position_table.dims();
        let attention = &model
            .layers
            .first()
            .ok_or_else(|| PackError {
                name: "layers".into(),
                message: "the model has no decoder layers".into(),
            })?
            .attention;
        let layers = model
            .layers
            .iter()
            .enumerate()
            .map(|(i, layer)| {
                let a = &layer.attention;
                let name = |part: &str| format!("layers.{i}.{part}");
                Ok(Layer {
                    qkv: pack_side_by_side(&name("attention.w_qkv"), &[&a.w_q, &a.w_k, &a.w_v])?,
                    fc: pack_linear(&name("attention.fc"), &a.fc)?,
                    attention_norm: Norm::new(
                        &name("attention.layer_norm"),
                        &a.layer_norm,
                        layer_norm_eps,
                    )?,
                    w_1: pack_linear(&name("ffn.w_1"), &layer.ffn.w_1)?,
                    w_2: pack_linear(&name("ffn.w_2"), &layer.ffn.w_2)?,
                    ffn_norm: Norm::new(
                        &name("ffn.layer_norm"),
                        &layer.ffn.layer_norm,
                        layer_norm_eps,
                    )?,
                })
            })
            .collect::<Result<Vec<_>, PackError>>()?;
        let positions = values("position_table", model.position_table.clone())?;
        debug_assert_eq!(positions.len(), rows * d_model);
        Ok(Self {
            time_mlp: model.time_mlp.clone(),
            start_conv: pack_linear("start_conv", &model.start_conv)?,
            positions,
            layers,
            linear_out: pack_linear("linear_out", &model.linear_out)?,
            d_model,
            n_heads: attention.n_heads,
            d_k: attention.d_k,
            d_v: attention.d_v,
        })
    }

    /// Largest number of frames per row (the position table's rows − 2).
    pub fn max_frames(&self) -> usize {
        self.positions.len() / self.d_model - 2
    }

    /// [`Denoiser::forward_encoded`] on packed weights.
    ///
    /// # Shapes
    /// - x_t: `[B, T, d_feats]`
    /// - cond: `[B, T, d_cond]`, row-major values (from [`Denoiser::encode_condition`])
    /// - steps: `[B]`
    /// - frame_mask: `[B, T]` row-major, 1 real / 0 padding
    /// - output: `[B, T, d_feats]`
    ///
    /// # Panics
    /// If the widths do not match the model or T exceeds [`Self::max_frames`]
    /// (the pipeline checks both when it loads a bundle).
    pub fn forward(
        &self,
        x_t: Tensor<3>,
        cond: &[f32],
        steps: Tensor<1, Int>,
        frame_mask: Option<&[f32]>,
    ) -> Tensor<3> {
        let device = x_t.device();
        let [b, t, d_feats] = x_t.dims();
        let x_values = x_t
            .into_data()
            .try_into_vec::<f32>()
            .expect("the denoiser runs in f32");
        let step_token = self
            .time_mlp
            .forward(steps)
            .into_data()
            .try_into_vec::<f32>()
            .expect("the denoiser runs in f32");
        let out = self.forward_values(&x_values, cond, &step_token, [b, t, d_feats], frame_mask);
        Tensor::from_data(TensorData::new(out, [b, t, self.linear_out.n()]), &device)
    }

    fn forward_values(
        &self,
        x_t: &[f32],
        cond: &[f32],
        step_token: &[f32],
        [b, t, d_feats]: [usize; 3],
        frame_mask: Option<&[f32]>,
    ) -> Vec<f32> {
        let d = self.d_model;
        let d_in = self.start_conv.k();
        let d_cond = d_in - d_feats;
        assert!(
            t <= self.max_frames(),
            "{t} frames, at most {}",
            self.max_frames()
        );
        assert_eq!(cond.len(), b * t * d_cond, "condition width");
        let tokens = t + 1;

        // [x_t ‖ cond] → start_conv: [B·T, D].
        let mut input = vec![0f32; b * t * d_in];
        for (row, out) in input.chunks_mut(d_in).enumerate() {
            out[..d_feats].copy_from_slice(&x_t[row * d_feats..(row + 1) * d_feats]);
            out[d_feats..].copy_from_slice(&cond[row * d_cond..(row + 1) * d_cond]);
        }
        let mut frames = vec![0f32; b * t * d];
        matmul(&input, b * t, d_in, &self.start_conv, &mut frames, d, true);

        // Step token first, then the frames, plus positions 1..=T+1: [B·(T+1), D].
        let mut x = vec![0f32; b * tokens * d];
        for bi in 0..b {
            for tok in 0..tokens {
                let src = if tok == 0 {
                    &step_token[bi * d..(bi + 1) * d]
                } else {
                    &frames[(bi * t + tok - 1) * d..(bi * t + tok) * d]
                };
                let pos = &self.positions[(tok + 1) * d..(tok + 2) * d];
                let dst = &mut x[(bi * tokens + tok) * d..(bi * tokens + tok + 1) * d];
                for ((o, s), p) in dst.iter_mut().zip(src).zip(pos) {
                    *o = s + p;
                }
            }
        }
        let token_mask: Option<Vec<f32>> = frame_mask.map(|m| {
            (0..b)
                .flat_map(|bi| std::iter::once(1.0).chain(m[bi * t..(bi + 1) * t].iter().copied()))
                .collect()
        });
        let mask = token_mask.as_deref();

        let rows = b * tokens;
        let (h, d_k, d_v) = (self.n_heads, self.d_k, self.d_v);
        let w_qkv = 2 * h * d_k + h * d_v;
        let mut qkv = vec![0f32; rows * w_qkv];
        let mut heads = vec![0f32; rows * h * d_v];
        let mut y = vec![0f32; rows * d];
        let mut hidden = Vec::new();
        for layer in &self.layers {
            // Attention.
            matmul(&x, rows, d, &layer.qkv, &mut qkv, w_qkv, true);
            let scale = 1.0 / (d_k as f32).sqrt();
            let per_head: Vec<Vec<f32>> = (0..b * h)
                .into_par_iter()
                .map(|job| {
                    let (bi, hi) = (job / h, job % h);
                    let base = bi * tokens * w_qkv;
                    let q = &qkv[base + hi * d_k..];
                    let k_t =
                        PackedMatrix::new(&qkv[base + h * d_k + hi * d_k..], d_k, tokens, 1, w_qkv);
                    let v = PackedMatrix::new(
                        &qkv[base + 2 * h * d_k + hi * d_v..],
                        tokens,
                        d_v,
                        w_qkv,
                        1,
                    );
                    let mut scores = vec![0f32; tokens * tokens];
                    matmul(q, tokens, w_qkv, &k_t, &mut scores, tokens, false);
                    for row in scores.chunks_mut(tokens) {
                        let max = row.iter().fold(f32::NEG_INFINITY, |m, &s| m.max(s)) * scale;
                        for s in row.iter_mut() {
                            *s = exp_nonpositive(*s * scale - max);
                        }
                        let inv = 1.0 / lane_sum(row, |v| v);
                        for s in row.iter_mut() {
                            *s *= inv;
                        }
                    }
                    let mut out = vec![0f32; tokens * d_v];
                    matmul(&scores, tokens, tokens, &v, &mut out, d_v, false);
                    out
                })
                .collect();
            for (job, out) in per_head.iter().enumerate() {
                let (bi, hi) = (job / h, job % h);
                for tok in 0..tokens {
                    let row = bi * tokens + tok;
                    heads[row * h * d_v + hi * d_v..row * h * d_v + (hi + 1) * d_v]
                        .copy_from_slice(&out[tok * d_v..(tok + 1) * d_v]);
                }
            }
            matmul(&heads, rows, h * d_v, &layer.fc, &mut y, d, true);
            layer.attention_norm.residual_in_place(&mut y, &x, mask);
            std::mem::swap(&mut x, &mut y);

            // Position-wise FFN.
            let d_ffn = layer.w_1.n();
            hidden.resize(rows * d_ffn, 0.0);
            matmul(&x, rows, d, &layer.w_1, &mut hidden, d_ffn, true);
            for v in hidden.iter_mut() {
                *v = v.max(0.0);
            }
            matmul(&hidden, rows, d_ffn, &layer.w_2, &mut y, d, true);
            layer.ffn_norm.residual_in_place(&mut y, &x, mask);
            std::mem::swap(&mut x, &mut y);
        }

        // Tokens 1..=T → linear_out.
        let mut frames_out = vec![0f32; b * t * d];
        for bi in 0..b {
            frames_out[bi * t * d..(bi + 1) * t * d]
                .copy_from_slice(&x[(bi * tokens + 1) * d..(bi * tokens + tokens) * d]);
        }
        let n_out = self.linear_out.n();
        let mut out = vec![0f32; b * t * n_out];
        matmul(
            &frames_out,
            b * t,
            d,
            &self.linear_out,
            &mut out,
            n_out,
            true,
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::denoiser::DenoiserConfig;

    fn random(shape: [usize; 3], device: &Device) -> Tensor<3> {
        Tensor::random(shape, burn::tensor::Distribution::Normal(0.0, 1.0), device)
    }

    #[test]
    fn exp_nonpositive_agrees_with_libm() {
        let mut worst = 0f32;
        for i in 0..=100_000 {
            let x = -87.0 * i as f32 / 100_000.0;
            let (got, want) = (exp_nonpositive(x), x.exp());
            worst = worst.max((got - want).abs() / want);
        }
        assert!(worst < 1e-6, "relative error {worst}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        // Below −87 the input is clamped: tiny, positive, never NaN.
        assert_eq!(exp_nonpositive(-1000.0), exp_nonpositive(-87.0));
        assert!(exp_nonpositive(-1000.0) > 0.0 && exp_nonpositive(-1000.0) < 1e-37);
    }

    #[test]
    fn lane_sum_is_the_sum() {
        let x: Vec<f32> = (0..37).map(|i| i as f32 * 0.5).collect();
        assert_eq!(lane_sum(&x, |v| v), x.iter().sum::<f32>());
        assert_eq!(lane_sum(&[], |v| v), 0.0);
    }

    #[test]
    fn packed_forward_matches_burn() {
        let device = Device::flex();
        device.seed(7);
        for config in [
            DenoiserConfig::small_stage2(),
            DenoiserConfig::new(6)
                .with_d_model(64)
                .with_n_layers(2)
                .with_n_heads(3)
                .with_d_k(20)
                .with_d_v(24)
                .with_d_ffn(96)
                .with_max_timesteps(41),
        ] {
            let model = config.init(&device);
            let (b, t) = (3, config.max_timesteps - 1);
            let d_cond = config.d_cond();
            let x = random([b, t, config.d_feats], &device);
            let cond = random([b, t, d_cond], &device);
            let steps =
                Tensor::<1, Int>::from_data(TensorData::new(vec![0i64, 517, 999], [b]), &device);
            let mask: Vec<f32> = (0..b * t)
                .map(|i| if i % t < t - 5 * (i / t) { 1.0 } else { 0.0 })
                .collect();
            let mask_tensor =
                Tensor::<2>::from_data(TensorData::new(mask.clone(), [b, t]), &device);
            let packed = PackedDenoiser::new(&model, config.layer_norm_eps).unwrap();
            let cond_values = cond.clone().into_data().try_into_vec::<f32>().unwrap();
            for with_mask in [false, true] {
                let want = model
                    .forward_encoded(
                        x.clone(),
                        cond.clone(),
                        steps.clone(),
                        with_mask.then(|| mask_tensor.clone()),
                    )
                    .into_data()
                    .try_into_vec::<f32>()
                    .unwrap();
                let got = packed
                    .forward(
                        x.clone(),
                        &cond_values,
                        steps.clone(),
                        with_mask.then_some(mask.as_slice()),
                    )
                    .into_data()
                    .try_into_vec::<f32>()
                    .unwrap();
                assert_eq!(got.len(), want.len());
                let worst = got
                    .iter()
                    .zip(&want)
                    .map(|(g, w)| (g - w).abs())
                    .fold(0f32, f32::max);
                assert!(worst < 1e-4, "d_model {}: {worst}", config.d_model);
            }
        }
    }
}
