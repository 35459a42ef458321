//! DDIM (Song, Meng, Ermon 2021, eq. 12) for an x₀-predicting network, as
//! lucidrains' `ddim_sample` writes it.
//!
//! Steps: `linspace(−1, T−1, S+1)` truncated toward zero and reversed, taken
//! in consecutive pairs (t, t_next); t_next = −1 means "return x̂₀". For
//! T = 1000 and S = 50 that is 999, 979, …, 19 and then x₀.
//!
//! Per pair: x̂₀ = clamp(f(x_t, t), −1, 1);
//! ε̂ = (x_t/√ᾱ_t − x̂₀)/√(1/ᾱ_t − 1);
//! σ = η·√((1 − ᾱ_t/ᾱ_next)(1 − ᾱ_next)/(1 − ᾱ_t));
//! x_next = √ᾱ_next·x̂₀ + √(1 − ᾱ_next − σ²)·ε̂ + σ·z.
//!
//! Noise order: x_T, then one draw per step with σ > 0 (none with η = 0);
//! with [`super::Inpaint`], one more draw per non-final step for the noised
//! known values.

use burn::prelude::*;

use super::{
    Denoise, NoiseSource, SampleSpec, Sampler, SamplerError, check_cancel, check_spec, clean_x0,
    impose_known, noise_tensor,
};
use crate::schedule::Schedule;

/// DDIM with `steps` network calls and stochasticity `eta`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DdimSampler {
    /// Number of network calls, 1..=schedule steps.
    pub steps: usize,
    /// η: 0 is deterministic DDIM, 1 matches DDPM's posterior variance.
    pub eta: f64,
}

impl DdimSampler {
    /// DDIM with η = 0.
    pub fn new(steps: usize) -> Self {
        Self { steps, eta: 0.0 }
    }
}

/// The (t, t_next) pairs of an S-step DDIM run on a T-step schedule;
/// `None` for t_next is the final jump to x₀.
pub fn ddim_timesteps(total: usize, steps: usize) -> Vec<(usize, Option<usize>)> {
    // torch.linspace(-1, T-1, S+1).int(): truncation toward zero.
    let times: Vec<i64> = (0..=steps)
        .rev()
        .map(|i| {
            let value = -1.0 + i as f64 * total as f64 / steps as f64;
            value.trunc() as i64
        })
        .collect();
    times
        .windows(2)
        .filter_map(|pair| {
            let t = usize::try_from(pair[0]).ok()?;
            Some((t, usize::try_from(pair[1]).ok()))
        })
        .collect()
}

impl Sampler for DdimSampler {
    fn steps(&self, _schedule: &Schedule) -> usize {
        self.steps
    }

    fn sample(
        &self,
        spec: SampleSpec<'_>,
        model: &mut dyn Denoise,
        noise: &mut dyn NoiseSource,
        on_step: &mut dyn FnMut(usize, usize),
    ) -> Result<Tensor<3>, SamplerError> {
        let schedule = spec.schedule;
        if self.steps == 0 || self.steps > schedule.steps() {
            return Err(SamplerError::InvalidSteps {
                requested: self.steps,
                max: schedule.steps(),
            });
        }
        check_spec(&spec, noise)?;
        let pairs = ddim_timesteps(schedule.steps(), self.steps);
        let steps = pairs.len();
        let mut x = noise_tensor(noise, spec.shape, spec.device); // [B, T, D] x_T
        for (done, &(t, next)) in pairs.iter().enumerate() {
            check_cancel(spec.cancel, done, steps)?;
            let x0 = clean_x0(&spec, model.predict_x0(x.clone(), t));
            x = match next {
                None => impose_known(&spec, x0, None, noise),
                Some(next) => {
                    let alpha = schedule.alphas_cumprod[t];
                    let alpha_next = schedule.alphas_cumprod[next];
                    let eps = (x * schedule.sqrt_recip_alphas_cumprod[t] as f32 - x0.clone())
                        / schedule.sqrt_recipm1_alphas_cumprod[t] as f32;
                    let sigma = self.eta
                        * ((1.0 - alpha / alpha_next) * (1.0 - alpha_next) / (1.0 - alpha)).sqrt();
                    let c = (1.0 - alpha_next - sigma * sigma).max(0.0).sqrt();
                    let mut x_next = x0 * alpha_next.sqrt() as f32 + eps * c as f32;
                    if sigma > 0.0 {
                        x_next =
                            x_next + noise_tensor(noise, spec.shape, spec.device) * sigma as f32;
                    }
                    impose_known(&spec, x_next, Some(next), noise)
                }
            };
            on_step(done + 1, steps);
        }
        Ok(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifty_steps_on_the_reference_schedule_start_at_999_and_end_with_x0() {
        let pairs = ddim_timesteps(1000, 50);
        assert_eq!(pairs.len(), 50);
        assert_eq!(pairs[0], (999, Some(979)));
        assert_eq!(pairs[48], (39, Some(19)));
        assert_eq!(pairs[49], (19, None));
    }

    #[test]
    fn full_step_count_visits_every_step() {
        let pairs = ddim_timesteps(1000, 1000);
        assert_eq!(pairs.len(), 1000);
        assert!(pairs.iter().enumerate().all(|(i, &(t, _))| t == 999 - i));
        assert_eq!(pairs[999], (0, None));
    }
}
