//! Exponential moving average of the weights, as `ema-pytorch` 0.0.10 does
//! it for the reference trainers (`EMA(model, beta=0.995, update_every=10)`
//! with the library defaults `update_after_step=100`, `inv_gamma=1`,
//! `power=2/3`, `min_value=0`).
//!
//! Per call of [`Ema::update`] (once per optimizer step): `step` is read and
//! incremented; nothing happens unless `step % update_every == 0`; up to
//! `update_after_step` the average is a copy of the model; afterwards
//! `ema ← ema + (1 − decay)(online − ema)` with
//! `decay = clamp(1 − (1 + e/inv_gamma)^(−power), 0, beta)`,
//! `e = max(step_after_increment − update_after_step − 1, 0)`, and decay 0
//! when `e = 0`.
//!
//! The average lives on the host as plain `f32` vectors, one per float
//! parameter in module visiting order; [`Ema::model`] writes it into a copy
//! of the online network.

use burn::module::{ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::denoiser::Denoiser;

/// EMA hyper-parameters (the reference's values by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EmaConfig {
    /// Upper bound of the decay (`beta`).
    pub beta: f32,
    /// Update every this many steps.
    pub update_every: u64,
    /// Copy the weights (no averaging) up to this step.
    pub update_after_step: u64,
    /// Warm-up time scale.
    pub inv_gamma: f32,
    /// Warm-up exponent.
    pub power: f32,
}

impl Default for EmaConfig {
    fn default() -> Self {
        Self {
            beta: 0.995,
            update_every: 10,
            update_after_step: 100,
            inv_gamma: 1.0,
            power: 2.0 / 3.0,
        }
    }
}

impl EmaConfig {
    /// The decay used by the update that leaves the counter at `step`.
    pub fn decay(&self, step: u64) -> f32 {
        let epoch = step.saturating_sub(self.update_after_step + 1) as f32;
        if epoch <= 0.0 {
            return 0.0;
        }
        let value = 1.0 - (1.0 + epoch / self.inv_gamma).powf(-self.power);
        value.clamp(0.0, self.beta)
    }
}

/// The running average.
#[derive(Debug, Clone)]
pub struct Ema {
    config: EmaConfig,
    step: u64,
    initted: bool,
    values: Vec<Vec<f32>>,
}

struct Collect(Vec<Vec<f32>>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        // A parameter whose data cannot be read as f32 is recorded empty;
        // `Ema::update` then refuses the model (length check).
        let values = param
            .val()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap_or_default();
        self.0.push(values);
    }
}

struct Write<'a> {
    values: &'a [Vec<f32>],
    next: usize,
}

impl ModuleMapper for Write<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let values = &self.values[self.next];
        self.next += 1;
        param.map(|t| {
            let shape = t.shape();
            let device = t.device();
            Tensor::from_data(TensorData::new(values.clone(), shape), &device)
        })
    }
}

/// Every float parameter of `model`, in visiting order.
pub fn parameters(model: &Denoiser) -> Vec<Vec<f32>> {
    let mut c = Collect(Vec::new());
    model.visit(&mut c);
    c.0
}

impl Ema {
    /// A fresh average (counter at 0).
    pub fn new(config: EmaConfig) -> Self {
        Self {
            config,
            step: 0,
            initted: false,
            values: Vec::new(),
        }
    }

    /// Restores a saved average.
    pub fn restore(config: EmaConfig, step: u64, values: Vec<Vec<f32>>) -> Self {
        Self {
            config,
            step,
            initted: !values.is_empty(),
            values,
        }
    }

    /// The update counter.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// The averaged parameters (empty before the first copy).
    pub fn values(&self) -> &[Vec<f32>] {
        &self.values
    }

    /// One `ema.update()` call after an optimizer step.
    pub fn update(&mut self, model: &Denoiser) {
        let step = self.step;
        self.step += 1;
        if !step.is_multiple_of(self.config.update_every) {
            return;
        }
        let online = parameters(model);
        if step <= self.config.update_after_step
            || !self.initted
            || online.len() != self.values.len()
        {
            self.values = online;
            self.initted = true;
            return;
        }
        let w = 1.0 - self.config.decay(self.step);
        for (avg, cur) in self.values.iter_mut().zip(&online) {
            for (a, c) in avg.iter_mut().zip(cur) {
                *a += w * (c - *a);
            }
        }
    }

    /// A copy of `online` (on its device, without autodiff) holding the
    /// averaged weights; the online weights when nothing was averaged yet.
    pub fn model(&self, online: &Denoiser) -> Denoiser {
        let plain = online.valid();
        if self.values.is_empty() {
            return plain;
        }
        let mut writer = Write {
            values: &self.values,
            next: 0,
        };
        plain.map(&mut writer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decay_warms_up_like_ema_pytorch() {
        let c = EmaConfig::default();
        assert_eq!(c.decay(100), 0.0);
        assert_eq!(c.decay(101), 0.0);
        // e = 10: 1 - 11^(-2/3)
        assert!((c.decay(111) - (1.0 - 11f32.powf(-2.0 / 3.0))).abs() < 1e-6);
        // Reaches the 0.995 cap about 2.8k steps after step 100.
        assert!(c.decay(2_700) < 0.995);
        assert_eq!(c.decay(3_000), 0.995);
    }
}
