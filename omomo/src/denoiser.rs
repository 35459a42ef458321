//! The OMOMO denoiser network: a conditional transformer that predicts the
//! clean motion x₀ from a noisy window x_t, the diffusion step t and a
//! per-frame condition.
//!
//! It reproduces `TransformerDiffusionModel` + `Decoder`
//! (`manip/model/transformer_module.py` and the two
//! `transformer_*_diffusion_model.py` files of `lijiaman/omomo_release`
//! @ a0d6d82) layer for layer, so the released checkpoints load into it
//! ([`crate::import`]):
//!
//! 1. `[x_t ‖ cond]` per frame → `start_conv` (a 1×1 Conv1d, i.e. a per-frame
//!    linear layer) → d_model;
//! 2. the step t → SinusoidalPosEmb(64) → Linear → GELU → Linear, **prepended
//!    as an extra token** (T + 1 tokens, the step token first);
//! 3. plus a frozen sinusoid position table, positions 1..=T+1 (row 0 is the
//!    zero padding row);
//! 4. `n_layers` post-LN decoder layers, full attention (no causal mask);
//!    the padding mask is *not* applied inside the softmax: each sublayer's
//!    output is multiplied by it instead, so padded tokens still act as keys
//!    and values, exactly as in the reference;
//! 5. `linear_out` on tokens 1..=T.
//!
//! Stage 1 (palms) conditions on `[object centroid (3) ‖ BPS-MLP(3072 → 256)]`;
//! its BPS MLP is part of this module ([`BpsMlp`]). The reference detaches the
//! whole condition, so the MLP never trains there; [`DenoiserConfig::train_bps_encoder`]
//! chooses. Stage 2 (full body) conditions on the masked pose (204).
//!
//! The network never sees the β schedule: that is [`crate::schedule`] and
//! [`crate::sampler`].

use burn::nn::{
    Dropout, DropoutConfig, Gelu, Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig,
    Relu,
};
use burn::prelude::*;
use burn::tensor::activation::softmax;

mod packed;
pub use packed::{PackError, PackedDenoiser};

/// Width of the object centroid at the front of the stage-1 condition.
pub const CENTROID_DIM: usize = 3;

/// The BPS projection MLP of stage 1 (`bps_encoder`:
/// `Linear(3072, 512) → ReLU → Linear(512, 256)`).
#[derive(Config, Debug)]
pub struct BpsMlpConfig {
    /// Input width: 1024 basis points × 3 deltas.
    #[config(default = 3072)]
    pub d_input: usize,
    /// Hidden width.
    #[config(default = 512)]
    pub d_hidden: usize,
    /// Output width, concatenated after the centroid.
    #[config(default = 256)]
    pub d_output: usize,
}

/// Configuration of a [`Denoiser`]; its `Default`-like presets are the
/// reference hyper-parameters (argparse defaults of both trainers).
#[derive(Config, Debug)]
pub struct DenoiserConfig {
    /// Width of the motion vector x (6 for stage 1, 204 for stage 2).
    pub d_feats: usize,
    /// Transformer width.
    #[config(default = 512)]
    pub d_model: usize,
    /// Number of decoder layers.
    #[config(default = 4)]
    pub n_layers: usize,
    /// Number of attention heads.
    #[config(default = 4)]
    pub n_heads: usize,
    /// Query/key width per head (the softmax temperature is √d_k).
    #[config(default = 256)]
    pub d_k: usize,
    /// Value width per head.
    #[config(default = 256)]
    pub d_v: usize,
    /// Hidden width of the position-wise FFN (equal to d_model in the reference).
    #[config(default = 512)]
    pub d_ffn: usize,
    /// Largest number of tokens (frames + the step token), `window + 1`;
    /// the position table has `max_timesteps + 1` rows.
    #[config(default = 121)]
    pub max_timesteps: usize,
    /// Width of the sinusoidal step embedding (`dim = 64`, hard-coded in
    /// `TransformerDiffusionModel.__init__`).
    #[config(default = 64)]
    pub d_step_embedding: usize,
    /// Hidden width of the step MLP (`time_dim = dim * 4`).
    #[config(default = 256)]
    pub d_step_hidden: usize,
    /// Dropout after attention probabilities, `fc` and the FFN (training only).
    #[config(default = 0.1)]
    pub dropout: f64,
    /// LayerNorm epsilon (`nn.LayerNorm` default).
    #[config(default = 1e-5)]
    pub layer_norm_eps: f64,
    /// Stage 1: the BPS MLP applied to the condition after the centroid.
    /// `None`: the condition is a masked motion vector of width `d_feats`.
    #[config(default = "None")]
    pub bps: Option<BpsMlpConfig>,
    /// Whether gradients flow into the BPS MLP. The reference detaches the
    /// condition (`src.transpose(1,2).detach()`), so its MLP keeps its random
    /// initialisation: `false` reproduces it, `true` is CHOIS's fix.
    #[config(default = false)]
    pub train_bps_encoder: bool,
}

impl DenoiserConfig {
    /// Stage 1 of the release: palms (6), condition centroid + BPS.
    pub fn reference_stage1() -> Self {
        Self::new(6).with_bps(Some(BpsMlpConfig::new()))
    }

    /// Stage 2 of the release: full body (24×3 positions + 22×6 rotations).
    pub fn reference_stage2() -> Self {
        Self::new(204)
    }

    /// A small stage 1 that trains on a CPU (d_model 256, 2 layers, 4×64 heads).
    pub fn small_stage1() -> Self {
        Self::small(Self::reference_stage1())
    }

    /// A small stage 2 that trains on a CPU (d_model 256, 2 layers, 4×64 heads).
    pub fn small_stage2() -> Self {
        Self::small(Self::reference_stage2())
    }

    fn small(config: Self) -> Self {
        config
            .with_d_model(256)
            .with_n_layers(2)
            .with_d_k(64)
            .with_d_v(64)
            .with_d_ffn(512)
    }

    /// Width of the raw condition the caller passes per frame: centroid +
    /// BPS deltas (3 + 3072) for stage 1, the masked pose (`d_feats`) otherwise.
    pub fn d_cond_raw(&self) -> usize {
        match &self.bps {
            Some(bps) => CENTROID_DIM + bps.d_input,
            None => self.d_feats,
        }
    }

    /// Width of the condition after encoding: 3 + 256 for stage 1.
    pub fn d_cond(&self) -> usize {
        match &self.bps {
            Some(bps) => CENTROID_DIM + bps.d_output,
            None => self.d_feats,
        }
    }

    /// Input width of `start_conv`: `d_feats + d_cond` (265 and 408 in the release).
    pub fn d_input_feats(&self) -> usize {
        self.d_feats + self.d_cond()
    }

    /// Builds the network with fresh weights, initialised as the reference
    /// does (`MultiHeadAttention.__init__`; PyTorch defaults elsewhere).
    pub fn init(&self, device: &Device) -> Denoiser {
        let linear = |d_input, d_output| LinearConfig::new(d_input, d_output).init(device);
        let layers = (0..self.n_layers)
            .map(|_| DecoderLayer {
                attention: self.init_attention(device),
                ffn: FeedForward {
                    w_1: linear(self.d_model, self.d_ffn),
                    w_2: linear(self.d_ffn, self.d_model),
                    activation: Relu::new(),
                    layer_norm: self.layer_norm(device),
                    dropout: DropoutConfig::new(self.dropout).init(),
                },
            })
            .collect();
        Denoiser {
            bps_encoder: self.bps.as_ref().map(|bps| BpsMlp {
                linear_1: linear(bps.d_input, bps.d_hidden),
                activation: Relu::new(),
                linear_2: linear(bps.d_hidden, bps.d_output),
            }),
            time_mlp: StepMlp {
                linear_1: linear(self.d_step_embedding, self.d_step_hidden),
                activation: Gelu::new(),
                linear_2: linear(self.d_step_hidden, self.d_model),
            },
            start_conv: linear(self.d_input_feats(), self.d_model),
            position_table: sinusoid_table(self.max_timesteps + 1, self.d_model, device),
            layers,
            linear_out: linear(self.d_model, self.d_feats),
            train_bps_encoder: self.train_bps_encoder,
        }
    }

    fn layer_norm(&self, device: &Device) -> LayerNorm {
        LayerNormConfig::new(self.d_model)
            .with_epsilon(self.layer_norm_eps)
            .init(device)
    }

    fn init_attention(&self, device: &Device) -> SelfAttention {
        // transformer_module.py: w_qs/w_ks ~ N(0, sqrt(2/(d_model+d_k))),
        // w_vs ~ N(0, sqrt(2/(d_model+d_v))), fc xavier_normal; biases keep
        // the PyTorch default.
        let normal = |d_out: usize, d_head: usize| {
            let mut layer = LinearConfig::new(self.d_model, d_out).init(device);
            let std = (2.0 / (self.d_model + d_head) as f64).sqrt();
            layer.weight = Initializer::Normal { mean: 0.0, std }.init_with(
                [self.d_model, d_out],
                Some(self.d_model),
                Some(d_out),
                device,
            );
            layer
        };
        let d_qk = self.n_heads * self.d_k;
        let d_values = self.n_heads * self.d_v;
        let fc = LinearConfig::new(d_values, self.d_model)
            .with_initializer(Initializer::XavierNormal { gain: 1.0 })
            .init(device);
        SelfAttention {
            w_q: normal(d_qk, self.d_k),
            w_k: normal(d_qk, self.d_k),
            w_v: normal(d_values, self.d_v),
            fc,
            layer_norm: self.layer_norm(device),
            attention_dropout: DropoutConfig::new(self.dropout).init(),
            dropout: DropoutConfig::new(self.dropout).init(),
            n_heads: self.n_heads,
            d_k: self.d_k,
            d_v: self.d_v,
        }
    }
}

/// Stage-1 BPS projection: `Linear → ReLU → Linear`.
#[derive(Module, Debug)]
pub struct BpsMlp {
    linear_1: Linear,
    activation: Relu,
    linear_2: Linear,
}

impl BpsMlp {
    /// # Shapes
    /// - bps: `[B, T, 3072]` BPS deltas, metres
    /// - output: `[B, T, 256]`
    pub fn forward(&self, bps: Tensor<3>) -> Tensor<3> {
        self.linear_2
            .forward(self.activation.forward(self.linear_1.forward(bps)))
    }
}

/// The step embedding MLP (`time_mlp.1` and `time_mlp.3`).
#[derive(Module, Debug)]
struct StepMlp {
    linear_1: Linear,
    activation: Gelu,
    linear_2: Linear,
}

impl StepMlp {
    /// `SinusoidalPosEmb(64)` → Linear → GELU → Linear.
    ///
    /// # Shapes
    /// - steps: `[B]`
    /// - output: `[B, D]`
    fn forward(&self, steps: Tensor<1, Int>) -> Tensor<2> {
        let [b] = steps.dims();
        let device = steps.device();
        let [d_embedding, _] = self.linear_1.weight.dims(); // [in, out]
        let half = d_embedding / 2;
        // SinusoidalPosEmb: freq_i = exp(-ln(10000)/(half-1) · i), in f32 as torch does.
        let scale = (10000f64.ln() / (half - 1) as f64) as f32;
        let freqs: Vec<f32> = (0..half).map(|i| (i as f32 * -scale).exp()).collect();
        let freqs =
            Tensor::<1>::from_data(TensorData::new(freqs, [half]), &device).unsqueeze_dim::<2>(0); // [1, 32]
        let angles = steps.float().reshape([b, 1]) * freqs; // [B, 32]
        let embedding = Tensor::cat(vec![angles.clone().sin(), angles.cos()], 1); // [B, 64]
        self.linear_2
            .forward(self.activation.forward(self.linear_1.forward(embedding)))
    }
}

/// Post-LN multi-head self-attention (`MultiHeadAttention`).
#[derive(Module, Debug)]
struct SelfAttention {
    w_q: Linear,
    w_k: Linear,
    w_v: Linear,
    fc: Linear,
    layer_norm: LayerNorm,
    attention_dropout: Dropout,
    dropout: Dropout,
    n_heads: usize,
    d_k: usize,
    d_v: usize,
}

impl SelfAttention {
    /// # Shapes
    /// - x: `[B, T+1, D]`
    /// - output: `[B, T+1, D]`
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let [b, tokens, _] = x.dims();
        let (h, d_k, d_v) = (self.n_heads, self.d_k, self.d_v);
        let split = |y: Tensor<3>, d_head: usize| {
            y.reshape([b, tokens, h, d_head]) // [B, T+1, H, d_head]
                .swap_dims(1, 2) // [B, H, T+1, d_head]
        };
        let q = split(self.w_q.forward(x.clone()), d_k); // [B, H, T+1, d_k]
        let k = split(self.w_k.forward(x.clone()), d_k); // [B, H, T+1, d_k]
        let v = split(self.w_v.forward(x.clone()), d_v); // [B, H, T+1, d_v]
        let scores = q.matmul(k.swap_dims(2, 3)) / (d_k as f64).sqrt(); // [B, H, T+1, T+1]
        let weights = self.attention_dropout.forward(softmax(scores, 3));
        let heads = weights
            .matmul(v) // [B, H, T+1, d_v]
            .swap_dims(1, 2) // [B, T+1, H, d_v]
            .reshape([b, tokens, h * d_v]); // [B, T+1, H·d_v]
        let out = self.dropout.forward(self.fc.forward(heads)); // [B, T+1, D]
        self.layer_norm.forward(out + x)
    }
}

/// Position-wise FFN (`PositionwiseFeedForward`: 1×1 conv → ReLU → 1×1 conv).
#[derive(Module, Debug)]
struct FeedForward {
    w_1: Linear,
    w_2: Linear,
    activation: Relu,
    layer_norm: LayerNorm,
    dropout: Dropout,
}

impl FeedForward {
    /// # Shapes
    /// - x: `[B, T+1, D]`
    /// - output: `[B, T+1, D]`
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let hidden = self.activation.forward(self.w_1.forward(x.clone())); // [B, T+1, d_ffn]
        let out = self.dropout.forward(self.w_2.forward(hidden)); // [B, T+1, D]
        self.layer_norm.forward(out + x)
    }
}

/// One post-LN decoder layer (`DecoderLayer`).
#[derive(Module, Debug)]
struct DecoderLayer {
    attention: SelfAttention,
    ffn: FeedForward,
}

impl DecoderLayer {
    /// # Shapes
    /// - x: `[B, T+1, D]`
    /// - token_mask: `[B, T+1, 1]`, 1 for real tokens, 0 for padding
    /// - output: `[B, T+1, D]`
    fn forward(&self, x: Tensor<3>, token_mask: Option<&Tensor<3>>) -> Tensor<3> {
        let masked = |y: Tensor<3>| match token_mask {
            Some(mask) => y * mask.clone(),
            None => y,
        };
        let x = masked(self.attention.forward(x));
        masked(self.ffn.forward(x))
    }
}

/// The denoiser. Build with [`DenoiserConfig::init`] (fresh weights) and
/// load weights with `burn::store` ([`crate::bundle`]) or
/// [`crate::import`] (reference checkpoints).
#[derive(Module, Debug)]
pub struct Denoiser {
    bps_encoder: Option<BpsMlp>,
    time_mlp: StepMlp,
    start_conv: Linear,
    /// Frozen sinusoid table `[max_timesteps + 1, D]`; a constant, not a
    /// parameter: it is rebuilt at init and never stored.
    position_table: Tensor<2>,
    layers: Vec<DecoderLayer>,
    linear_out: Linear,
    train_bps_encoder: bool,
}

impl Denoiser {
    /// Turns the raw per-frame condition into what `start_conv` sees. Call
    /// it once per sampling run: it does not depend on x_t or t.
    ///
    /// Stage 1: `[centroid ‖ BPS-MLP(bps)]`, detached unless the config says
    /// `train_bps_encoder`. Stage 2: the masked pose, unchanged.
    ///
    /// # Shapes
    /// - cond_raw: `[B, T, d_cond_raw]` (3 + 3072, or d_feats)
    /// - output: `[B, T, d_cond]` (3 + 256, or d_feats)
    pub fn encode_condition(&self, cond_raw: Tensor<3>) -> Tensor<3> {
        let Some(bps_encoder) = &self.bps_encoder else {
            return cond_raw;
        };
        let [b, t, d] = cond_raw.dims();
        let centroid = cond_raw.clone().slice([0..b, 0..t, 0..CENTROID_DIM]); // [B, T, 3]
        let bps = cond_raw.slice([0..b, 0..t, CENTROID_DIM..d]); // [B, T, 3072]
        let encoded = Tensor::cat(vec![centroid, bps_encoder.forward(bps)], 2); // [B, T, 259]
        if self.train_bps_encoder {
            encoded
        } else {
            encoded.detach()
        }
    }

    /// Predicts x₀ from an already encoded condition (see
    /// [`Self::encode_condition`]).
    ///
    /// `frame_mask` marks real frames (1) and padding (0); `None` means all
    /// frames are real. The step token is always real.
    ///
    /// # Shapes
    /// - x_t: `[B, T, d_feats]`, T ≤ max_timesteps − 1
    /// - cond: `[B, T, d_cond]`
    /// - steps: `[B]` diffusion step per row, 0..1000
    /// - frame_mask: `[B, T]`
    /// - output: `[B, T, d_feats]` predicted x₀
    pub fn forward_encoded(
        &self,
        x_t: Tensor<3>,
        cond: Tensor<3>,
        steps: Tensor<1, Int>,
        frame_mask: Option<Tensor<2>>,
    ) -> Tensor<3> {
        let [b, t, _] = x_t.dims();
        let device = x_t.device();
        let frames = self.start_conv.forward(Tensor::cat(vec![x_t, cond], 2)); // [B, T, D]
        let step_token = self.step_embedding(steps).unsqueeze_dim::<3>(1); // [B, 1, D]
        let tokens = Tensor::cat(vec![step_token, frames], 1); // [B, T+1, D]
        let [_, d_model] = self.position_table.dims();
        // Positions 1..=T+1: the step token takes position 1, row 0 is padding.
        let positions = self
            .position_table
            .clone()
            .slice([1..t + 2, 0..d_model]) // [T+1, D]
            .unsqueeze_dim::<3>(0); // [1, T+1, D]
        let mut x = tokens + positions; // [B, T+1, D]
        let token_mask = frame_mask.map(|mask| {
            let step_valid = Tensor::<2>::ones([b, 1], &device);
            Tensor::cat(vec![step_valid, mask], 1).unsqueeze_dim::<3>(2) // [B, T+1, 1]
        });
        for layer in &self.layers {
            x = layer.forward(x, token_mask.as_ref());
        }
        let frames_out = x.slice([0..b, 1..t + 1, 0..d_model]); // [B, T, D]
        self.linear_out.forward(frames_out) // [B, T, d_feats]
    }

    /// Encodes the condition and predicts x₀ in one call (training).
    ///
    /// # Shapes
    /// - x_t: `[B, T, d_feats]`
    /// - cond_raw: `[B, T, d_cond_raw]`
    /// - steps: `[B]`
    /// - frame_mask: `[B, T]`
    /// - output: `[B, T, d_feats]`
    pub fn forward(
        &self,
        x_t: Tensor<3>,
        cond_raw: Tensor<3>,
        steps: Tensor<1, Int>,
        frame_mask: Option<Tensor<2>>,
    ) -> Tensor<3> {
        let cond = self.encode_condition(cond_raw);
        self.forward_encoded(x_t, cond, steps, frame_mask)
    }

    /// The step token: `SinusoidalPosEmb(64)` → Linear → GELU → Linear.
    ///
    /// # Shapes
    /// - steps: `[B]`
    /// - output: `[B, D]`
    fn step_embedding(&self, steps: Tensor<1, Int>) -> Tensor<2> {
        self.time_mlp.forward(steps)
    }

    /// The frozen position table `[max_timesteps + 1, D]` (for checks at import).
    pub fn position_table(&self) -> Tensor<2> {
        self.position_table.clone()
    }
}

/// `get_sinusoid_encoding_table(n_position, d_hid, padding_idx=0)`:
/// `angle(pos, i) = pos / 10000^(2⌊i/2⌋/d)`, sin on even columns, cos on odd,
/// row 0 zeroed. Computed in f64 (numpy in the reference) and stored as f32.
///
/// # Shapes
/// - output: `[rows, d]`
pub fn sinusoid_table(rows: usize, d: usize, device: &Device) -> Tensor<2> {
    let mut table = vec![0f32; rows * d];
    for pos in 1..rows {
        for i in 0..d {
            let angle = pos as f64 / 10000f64.powf((2 * (i / 2)) as f64 / d as f64);
            table[pos * d + i] = if i % 2 == 0 { angle.sin() } else { angle.cos() } as f32;
        }
    }
    Tensor::from_data(TensorData::new(table, [rows, d]), device)
}
