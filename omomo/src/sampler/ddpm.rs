//! The reference ancestral sampler (`p_sample_loop` / `p_sample` of
//! `CondGaussianDiffusion`, lucidrains' denoising-diffusion-pytorch with
//! `objective="pred_x0"`, `clip_denoised=True`).
//!
//! For t = T−1 … 0: x̂₀ = clamp(f(x_t, t), −1, 1);
//! μ = coef1_t·x̂₀ + coef2_t·x_t; x_{t−1} = μ + exp(½·ln β̃_t)·z, with no
//! noise at t = 0 (Ho et al. 2020, eq. 7, fixed-small variance).
//!
//! Noise order, which a reference must follow to reproduce a run: x_T, then
//! one draw per step t > 0 (none at t = 0); with [`super::Inpaint`], one more
//! draw per step t > 0 for the noised known values, after the step's own.

use burn::prelude::*;

use super::{
    Denoise, NoiseSource, SampleSpec, Sampler, SamplerError, check_cancel, check_spec, clean_x0,
    impose_known, noise_tensor,
};
use crate::schedule::Schedule;

/// The reference DDPM sampler; it takes every step of the schedule.
#[derive(Debug, Clone, Copy, Default)]
pub struct DdpmSampler;

impl Sampler for DdpmSampler {
    fn steps(&self, schedule: &Schedule) -> usize {
        schedule.steps()
    }

    fn sample(
        &self,
        spec: SampleSpec<'_>,
        model: &mut dyn Denoise,
        noise: &mut dyn NoiseSource,
        on_step: &mut dyn FnMut(usize, usize),
    ) -> Result<Tensor<3>, SamplerError> {
        check_spec(&spec, noise)?;
        let schedule = spec.schedule;
        let steps = schedule.steps();
        let mut x = noise_tensor(noise, spec.shape, spec.device); // [B, T, D] x_T
        for (done, t) in (0..steps).rev().enumerate() {
            check_cancel(spec.cancel, done, steps)?;
            let x0 = clean_x0(&spec, model.predict_x0(x.clone(), t));
            let mean = x0 * schedule.posterior_mean_coef1[t] as f32
                + x * schedule.posterior_mean_coef2[t] as f32;
            x = if t > 0 {
                let std = (0.5 * schedule.posterior_log_variance_clipped[t] as f32).exp();
                let z = noise_tensor(noise, spec.shape, spec.device);
                let x_prev = mean + z * std;
                impose_known(&spec, x_prev, Some(t - 1), noise)
            } else {
                impose_known(&spec, mean, None, noise)
            };
            on_step(done + 1, steps);
        }
        Ok(x)
    }
}
