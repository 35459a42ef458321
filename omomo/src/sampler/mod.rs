//! Reverse-diffusion samplers for an x₀-predicting denoiser (`objective =
//! "pred_x0"` in both released models).
//!
//! - [`ddpm`]: the reference's ancestral sampler (`p_sample_loop`, all 1000
//!   steps, x₀ clamped to [−1, 1], fixed-small posterior variance).
//! - [`ddim`]: DDIM (Song et al. 2021, eq. 12) on any subset of the steps,
//!   η configurable (0 = deterministic given x_T). Not in OMOMO; it trades a
//!   little quality for 20× fewer network calls.
//!
//! The samplers know no network: they call a [`Denoise`] closure
//! `(x_t, t) → x̂₀`. Noise comes from a [`NoiseSource`] drawn on the CPU
//! with a seeded generator ([`RowNoise`]), so a run is reproducible from its
//! seed and independent of burn's process-wide RNG. An optional [`Inpaint`]
//! replaces known entries at every step (long-capture stitching), a progress
//! callback sees every step, and a cancellation flag is checked before each
//! network call.

pub mod ddim;
pub mod ddpm;

use std::sync::atomic::{AtomicBool, Ordering};

use burn::prelude::*;

use crate::rng::LegacyRandomState;
use crate::schedule::Schedule;

pub use ddim::DdimSampler;
pub use ddpm::DdpmSampler;

/// Which sampler a request uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SamplerKind {
    /// The reference ancestral sampler over every step of the schedule.
    Ddpm,
    /// DDIM over `steps` evenly spaced steps (see [`ddim::ddim_timesteps`]).
    Ddim {
        /// Number of network calls, 1..=schedule steps.
        steps: usize,
    },
}

/// Errors of a sampling run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SamplerError {
    /// The cancellation flag was set; `step` network calls had been made.
    #[error("sampling canceled after {step} of {steps} steps")]
    Canceled {
        /// Steps completed before the flag was seen.
        step: usize,
        /// Steps the run would have taken.
        steps: usize,
    },
    /// DDIM was asked for more steps than the schedule has, or none.
    #[error("ddim needs 1..={max} steps, got {requested}")]
    InvalidSteps {
        /// Requested step count.
        requested: usize,
        /// The schedule's step count.
        max: usize,
    },
    /// The noise source has a different number of rows than the batch.
    #[error("noise source has {rows} rows but the batch has {batch}")]
    NoiseRows {
        /// Rows of the noise source.
        rows: usize,
        /// Batch size of the request.
        batch: usize,
    },
    /// The inpainting tensors do not have the sample's shape.
    #[error("inpaint {what} has shape {got:?}, expected {expected:?}")]
    InpaintShape {
        /// `known` or `mask`.
        what: &'static str,
        /// Its shape.
        got: [usize; 3],
        /// The sample's shape.
        expected: [usize; 3],
    },
}

/// The network as the samplers see it: `(x_t [B, T, D], t) → x̂₀ [B, T, D]`.
pub trait Denoise {
    /// Predicts x₀ for the whole batch at step `t`.
    fn predict_x0(&mut self, x_t: Tensor<3>, t: usize) -> Tensor<3>;
}

impl<F: FnMut(Tensor<3>, usize) -> Tensor<3>> Denoise for F {
    fn predict_x0(&mut self, x_t: Tensor<3>, t: usize) -> Tensor<3> {
        self(x_t, t)
    }
}

/// Standard-normal noise for a batch.
pub trait NoiseSource {
    /// Number of batch rows the source serves.
    fn rows(&self) -> usize;
    /// Draws `[rows, t, d]` standard-normal values, row-major.
    fn draw(&mut self, t: usize, d: usize) -> Vec<f32>;
}

/// One seeded stream per batch row: row `b` draws its `t × d` values from
/// its own numpy-compatible `RandomState` ([`crate::rng`]), so a sample does
/// not depend on which other samples share its batch, and a Python reference
/// reproduces it with `np.random.RandomState(seed_b).standard_normal((t, d))`.
#[derive(Debug, Clone)]
pub struct RowNoise {
    streams: Vec<LegacyRandomState>,
}

impl RowNoise {
    /// One stream per seed, in row order.
    pub fn new(seeds: &[u32]) -> Self {
        Self {
            streams: seeds.iter().map(|&s| LegacyRandomState::seed(s)).collect(),
        }
    }
}

impl NoiseSource for RowNoise {
    fn rows(&self) -> usize {
        self.streams.len()
    }

    fn draw(&mut self, t: usize, d: usize) -> Vec<f32> {
        let mut values = Vec::with_capacity(self.streams.len() * t * d);
        for stream in &mut self.streams {
            values.extend((0..t * d).map(|_| stream.standard_normal() as f32));
        }
        values
    }
}

/// Known entries to impose during sampling ("replacement" conditioning):
/// wherever `mask` is 1, x̂₀ is replaced by `known` and x_t by `known`
/// noised to the current step, so the free entries are generated
/// consistently with the known ones (e.g. the overlap with the previous
/// window of a long capture).
#[derive(Debug, Clone)]
pub struct Inpaint {
    /// Known clean values, `[B, T, D]`, in the model's (normalised) space.
    pub known: Tensor<3>,
    /// 1 where `known` applies, 0 elsewhere, `[B, T, D]`.
    pub mask: Tensor<3>,
}

impl Inpaint {
    fn check(&self, shape: [usize; 3]) -> Result<(), SamplerError> {
        for (what, tensor) in [("known", &self.known), ("mask", &self.mask)] {
            let got = tensor.dims();
            if got != shape {
                return Err(SamplerError::InpaintShape {
                    what,
                    got,
                    expected: shape,
                });
            }
        }
        Ok(())
    }

    /// `x·(1−m) + y·m`.
    fn replace(&self, x: Tensor<3>, y: Tensor<3>) -> Tensor<3> {
        let keep = self.mask.clone().neg().add_scalar(1.0);
        x * keep + y * self.mask.clone()
    }
}

/// What every sampler needs besides the network and the noise.
#[derive(Clone, Copy)]
pub struct SampleSpec<'a> {
    /// The diffusion schedule the network was trained with.
    pub schedule: &'a Schedule,
    /// Where the tensors live.
    pub device: &'a Device,
    /// `[B, T, D]` of the sample.
    pub shape: [usize; 3],
    /// Optional replacement conditioning.
    pub inpaint: Option<&'a Inpaint>,
    /// Checked before every network call.
    pub cancel: &'a AtomicBool,
}

/// A sampler: runs the reverse process from pure noise to x₀.
pub trait Sampler {
    /// Number of network calls this sampler makes on `schedule`.
    fn steps(&self, schedule: &Schedule) -> usize;

    /// Samples x₀ `[B, T, D]`. `on_step(done, steps)` is called after every
    /// network call.
    fn sample(
        &self,
        spec: SampleSpec<'_>,
        model: &mut dyn Denoise,
        noise: &mut dyn NoiseSource,
        on_step: &mut dyn FnMut(usize, usize),
    ) -> Result<Tensor<3>, SamplerError>;
}

/// `[rows, t, d]` noise from `noise` as a tensor.
pub(crate) fn noise_tensor(
    noise: &mut dyn NoiseSource,
    shape: [usize; 3],
    device: &Device,
) -> Tensor<3> {
    let [b, t, d] = shape;
    Tensor::from_data(TensorData::new(noise.draw(t, d), [b, t, d]), device)
}

/// Validates the spec against the noise source.
pub(crate) fn check_spec(
    spec: &SampleSpec<'_>,
    noise: &dyn NoiseSource,
) -> Result<(), SamplerError> {
    if noise.rows() != spec.shape[0] {
        return Err(SamplerError::NoiseRows {
            rows: noise.rows(),
            batch: spec.shape[0],
        });
    }
    if let Some(inpaint) = spec.inpaint {
        inpaint.check(spec.shape)?;
    }
    Ok(())
}

/// Errors with [`SamplerError::Canceled`] when the flag is set.
pub(crate) fn check_cancel(
    cancel: &AtomicBool,
    step: usize,
    steps: usize,
) -> Result<(), SamplerError> {
    if cancel.load(Ordering::Relaxed) {
        Err(SamplerError::Canceled { step, steps })
    } else {
        Ok(())
    }
}

/// Imposes the known entries on x at step `t` (`None`: the clean end, x₀):
/// `q_sample(known, t) = √ᾱ_t·known + √(1−ᾱ_t)·ε` where the mask is 1.
pub(crate) fn impose_known(
    spec: &SampleSpec<'_>,
    x: Tensor<3>,
    t: Option<usize>,
    noise: &mut dyn NoiseSource,
) -> Tensor<3> {
    let Some(inpaint) = spec.inpaint else {
        return x;
    };
    let target = match t {
        None => inpaint.known.clone(),
        Some(t) => {
            let eps = noise_tensor(noise, spec.shape, spec.device);
            inpaint.known.clone() * spec.schedule.sqrt_alphas_cumprod[t] as f32
                + eps * spec.schedule.sqrt_one_minus_alphas_cumprod[t] as f32
        }
    };
    inpaint.replace(x, target)
}

/// Clamps x̂₀ to [−1, 1] (`clip_denoised=True`) and imposes known entries.
pub(crate) fn clean_x0(spec: &SampleSpec<'_>, x0: Tensor<3>) -> Tensor<3> {
    let x0 = x0.clamp(-1.0, 1.0);
    match spec.inpaint {
        Some(inpaint) => inpaint.replace(x0, inpaint.known.clone()),
        None => x0,
    }
}
