//! The diffusion noise schedule: the cosine β schedule of Nichol & Dhariwal
//! (2021, eq. 17) and every buffer the reference derives from it.
//!
//! The reference (`cosine_beta_schedule` and `CondGaussianDiffusion.__init__`
//! in both `manip/model/transformer_*_diffusion_model.py` of
//! `lijiaman/omomo_release`, adapted from lucidrains'
//! denoising-diffusion-pytorch) computes the schedule in float64 and stores
//! float32 buffers. [`Schedule`] keeps the float64 values; the samplers cast
//! to f32 when they scale tensors, as the reference does.
//!
//! This module has no network and no tensor code: it is plain arrays.

/// Number of diffusion steps of the released models (`timesteps=1000`).
pub const REFERENCE_TIMESTEPS: usize = 1000;

/// Offset `s` of the cosine schedule (Nichol & Dhariwal eq. 17), the
/// reference's default.
pub const COSINE_S: f64 = 0.008;

/// Upper clip of β (`torch.clip(betas, 0, 0.999)` in the reference).
pub const MAX_BETA: f64 = 0.999;

/// Lower clamp of the posterior variance before its log
/// (`posterior_variance.clamp(min=1e-20)`).
const MIN_POSTERIOR_VARIANCE: f64 = 1e-20;

/// All per-step buffers of a Gaussian diffusion, index `t` in `0..steps`.
///
/// Names follow the reference buffers (`alphas_cumprod` is ᾱ_t, and so on).
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// β_t.
    pub betas: Vec<f64>,
    /// ᾱ_t = Π_{s≤t} (1 − β_s).
    pub alphas_cumprod: Vec<f64>,
    /// ᾱ_{t−1}, with ᾱ_{−1} = 1.
    pub alphas_cumprod_prev: Vec<f64>,
    /// √ᾱ_t.
    pub sqrt_alphas_cumprod: Vec<f64>,
    /// √(1 − ᾱ_t).
    pub sqrt_one_minus_alphas_cumprod: Vec<f64>,
    /// ln(1 − ᾱ_t).
    pub log_one_minus_alphas_cumprod: Vec<f64>,
    /// √(1 / ᾱ_t).
    pub sqrt_recip_alphas_cumprod: Vec<f64>,
    /// √(1 / ᾱ_t − 1).
    pub sqrt_recipm1_alphas_cumprod: Vec<f64>,
    /// β̃_t = β_t (1 − ᾱ_{t−1}) / (1 − ᾱ_t), the posterior q(x_{t−1} | x_t, x_0) variance.
    pub posterior_variance: Vec<f64>,
    /// ln(max(β̃_t, 1e-20)); at t = 0 β̃ is 0, so this is ln(1e-20).
    pub posterior_log_variance_clipped: Vec<f64>,
    /// Coefficient of x_0 in the posterior mean: β_t √ᾱ_{t−1} / (1 − ᾱ_t).
    pub posterior_mean_coef1: Vec<f64>,
    /// Coefficient of x_t in the posterior mean: (1 − ᾱ_{t−1}) √α_t / (1 − ᾱ_t).
    pub posterior_mean_coef2: Vec<f64>,
}

impl Schedule {
    /// The cosine schedule with `steps` steps (the reference uses
    /// [`REFERENCE_TIMESTEPS`]).
    ///
    /// `ᾱ(t) = cos²((t/T + s)/(1 + s) · π/2) / ᾱ(0)` on the grid
    /// `t = 0..=T`, then `β_t = clip(1 − ᾱ(t+1)/ᾱ(t), 0, 0.999)`.
    /// `steps` must be at least 1; zero gives an empty schedule.
    pub fn cosine(steps: usize) -> Self {
        Self::from_betas(cosine_betas(steps, COSINE_S))
    }

    /// The reference schedule: cosine, 1000 steps.
    pub fn reference() -> Self {
        Self::cosine(REFERENCE_TIMESTEPS)
    }

    /// Derives every buffer from β, as `CondGaussianDiffusion.__init__` does.
    pub fn from_betas(betas: Vec<f64>) -> Self {
        let mut alphas_cumprod = Vec::with_capacity(betas.len());
        let mut running = 1.0f64;
        for beta in &betas {
            running *= 1.0 - beta;
            alphas_cumprod.push(running);
        }
        let alphas_cumprod_prev: Vec<f64> = std::iter::once(1.0)
            .chain(alphas_cumprod.iter().copied())
            .take(betas.len())
            .collect();
        let map = |f: &dyn Fn(usize) -> f64| (0..betas.len()).map(f).collect::<Vec<f64>>();
        let sqrt_alphas_cumprod = map(&|t| alphas_cumprod[t].sqrt());
        let sqrt_one_minus_alphas_cumprod = map(&|t| (1.0 - alphas_cumprod[t]).sqrt());
        let log_one_minus_alphas_cumprod = map(&|t| (1.0 - alphas_cumprod[t]).ln());
        let sqrt_recip_alphas_cumprod = map(&|t| (1.0 / alphas_cumprod[t]).sqrt());
        let sqrt_recipm1_alphas_cumprod = map(&|t| (1.0 / alphas_cumprod[t] - 1.0).sqrt());
        let posterior_variance =
            map(&|t| betas[t] * (1.0 - alphas_cumprod_prev[t]) / (1.0 - alphas_cumprod[t]));
        let posterior_log_variance_clipped =
            map(&|t| posterior_variance[t].max(MIN_POSTERIOR_VARIANCE).ln());
        let posterior_mean_coef1 =
            map(&|t| betas[t] * alphas_cumprod_prev[t].sqrt() / (1.0 - alphas_cumprod[t]));
        let posterior_mean_coef2 = map(&|t| {
            (1.0 - alphas_cumprod_prev[t]) * (1.0 - betas[t]).sqrt() / (1.0 - alphas_cumprod[t])
        });
        Self {
            betas,
            alphas_cumprod,
            alphas_cumprod_prev,
            sqrt_alphas_cumprod,
            sqrt_one_minus_alphas_cumprod,
            log_one_minus_alphas_cumprod,
            sqrt_recip_alphas_cumprod,
            sqrt_recipm1_alphas_cumprod,
            posterior_variance,
            posterior_log_variance_clipped,
            posterior_mean_coef1,
            posterior_mean_coef2,
        }
    }

    /// Number of diffusion steps.
    pub fn steps(&self) -> usize {
        self.betas.len()
    }

    /// The buffers as the reference stores them (`register_buffer` casts
    /// to float32), by reference name, for comparison with a checkpoint.
    pub fn named_buffers(&self) -> [(&'static str, &[f64]); 12] {
        [
            ("betas", &self.betas),
            ("alphas_cumprod", &self.alphas_cumprod),
            ("alphas_cumprod_prev", &self.alphas_cumprod_prev),
            ("sqrt_alphas_cumprod", &self.sqrt_alphas_cumprod),
            (
                "sqrt_one_minus_alphas_cumprod",
                &self.sqrt_one_minus_alphas_cumprod,
            ),
            (
                "log_one_minus_alphas_cumprod",
                &self.log_one_minus_alphas_cumprod,
            ),
            ("sqrt_recip_alphas_cumprod", &self.sqrt_recip_alphas_cumprod),
            (
                "sqrt_recipm1_alphas_cumprod",
                &self.sqrt_recipm1_alphas_cumprod,
            ),
            ("posterior_variance", &self.posterior_variance),
            (
                "posterior_log_variance_clipped",
                &self.posterior_log_variance_clipped,
            ),
            ("posterior_mean_coef1", &self.posterior_mean_coef1),
            ("posterior_mean_coef2", &self.posterior_mean_coef2),
        ]
    }
}

/// β of the cosine schedule (`cosine_beta_schedule(timesteps, s)`), float64.
fn cosine_betas(steps: usize, s: f64) -> Vec<f64> {
    if steps == 0 {
        return Vec::new();
    }
    let total = steps as f64;
    // torch.linspace(0, T, T + 1, dtype=float64) gives exactly the integers.
    let alpha_bar = |i: usize| {
        let x = i as f64;
        (((x / total) + s) / (1.0 + s) * std::f64::consts::PI * 0.5)
            .cos()
            .powi(2)
    };
    let first = alpha_bar(0);
    (0..steps)
        .map(|i| {
            let ratio = (alpha_bar(i + 1) / first) / (alpha_bar(i) / first);
            (1.0 - ratio).clamp(0.0, MAX_BETA)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn betas_rise_monotonically_and_the_last_is_clipped() {
        let schedule = Schedule::reference();
        assert_eq!(schedule.steps(), 1000);
        assert!(schedule.betas.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(schedule.betas[999], MAX_BETA);
        assert!(schedule.betas[0] > 0.0 && schedule.betas[0] < 1e-4);
    }

    #[test]
    fn posterior_variance_is_zero_at_the_first_step() {
        let schedule = Schedule::reference();
        assert_eq!(schedule.posterior_variance[0], 0.0);
        assert_eq!(
            schedule.posterior_log_variance_clipped[0],
            MIN_POSTERIOR_VARIANCE.ln()
        );
        assert_eq!(schedule.alphas_cumprod_prev[0], 1.0);
    }
}
