//! Training both OMOMO stages on burn's autodiff (any device the caller
//! passes; the shipped default model was trained on flex, the CPU backend).
//!
//! The reference recipe (`shared/spec/omomo.md` §4, §8): x₀ prediction,
//! L1 on x₀ masked to real frames and averaged over every entry, timesteps
//! uniform in 0..1000 on the cosine schedule, Adam at 2e-4 without weight
//! decay or clipping, EMA 0.995 with the `ema-pytorch` warm-up ([`ema`]),
//! NaN losses skipped. Stage 1 learns the palms (6) from the object
//! (centroid and BPS through the detached random BPS MLP, as released);
//! stage 2 learns the body (204) from the palms, the other 198 condition
//! dims being fresh Gaussian noise.
//!
//! Windows come from [`samples`] (the same canonical frame as synthesis);
//! statistics from the training windows only. Checkpoints ([`checkpoint`])
//! hold the online weights with their parameter ids (Burnpack), the Adam
//! state, the EMA and the counters, so a run resumes where it stopped.
//! Entry points: [`train_stage`] (library), [`cli::run`] (the `omomo train`
//! subcommand) and `examples/train_default.rs` (the shipped model).

pub mod checkpoint;
pub mod cli;
pub mod ema;
pub mod run;
pub mod samples;

use std::path::PathBuf;

pub use run::{TrainData, TrainOutcome, train_stage};

use crate::denoiser::DenoiserConfig;
use ema::EmaConfig;

/// Which network is trained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Stage {
    /// Stage 1: palm trajectories from the object.
    Palms,
    /// Stage 2: the full body from the palms.
    Body,
}

impl Stage {
    /// 1 or 2.
    pub fn number(self) -> u8 {
        match self {
            Stage::Palms => 1,
            Stage::Body => 2,
        }
    }

    /// The stage numbered `n`.
    pub fn from_number(n: u8) -> Option<Self> {
        match n {
            1 => Some(Stage::Palms),
            2 => Some(Stage::Body),
            _ => None,
        }
    }
}

/// Everything a training run needs besides the data.
#[derive(Debug, Clone)]
pub struct TrainConfig {
    /// The stage.
    pub stage: Stage,
    /// The network (width must match the stage: 6 or 204).
    pub model: DenoiserConfig,
    /// Windows per optimizer step.
    pub batch_size: usize,
    /// Stop when the step counter reaches this (a resumed run continues
    /// up to it).
    pub steps: usize,
    /// Stop earlier once this much wall time has passed in this run, seconds.
    pub max_wall_s: Option<f64>,
    /// Adam learning rate (2e-4 in the reference).
    pub learning_rate: f64,
    /// EMA settings.
    pub ema: EmaConfig,
    /// Seed of batches, timesteps, noise and weights.
    pub seed: u64,
    /// Steps between progress reports.
    pub log_every: usize,
    /// Steps between validation losses (0: never).
    pub val_every: usize,
    /// Steps between checkpoints (0: only at the end).
    pub checkpoint_every: usize,
    /// Where checkpoints go; an existing checkpoint there is resumed.
    pub checkpoint_dir: Option<PathBuf>,
    /// Weights (a stage's `.safetensors`, e.g. from a shipped bundle) that a
    /// run without a checkpoint starts from instead of a random
    /// initialisation: fine-tuning. Ignored when a checkpoint is resumed.
    pub init_weights: Option<PathBuf>,
}

impl TrainConfig {
    /// The reference recipe for `stage` with network `model`.
    pub fn reference(stage: Stage, model: DenoiserConfig) -> Self {
        Self {
            stage,
            model,
            batch_size: 32,
            steps: 400_000,
            max_wall_s: None,
            learning_rate: 2e-4,
            ema: EmaConfig::default(),
            seed: 0,
            log_every: 50,
            val_every: 500,
            checkpoint_every: 2_000,
            checkpoint_dir: None,
            init_weights: None,
        }
    }
}

/// What happened, reported through the progress callback.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProgressEvent {
    /// A regular report every `log_every` steps.
    Step,
    /// A validation loss was computed.
    Validation,
    /// A checkpoint was written.
    Checkpoint,
    /// Training stopped.
    Done,
}

/// One progress report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainProgress {
    /// The stage.
    pub stage: Stage,
    /// What triggered the report.
    pub event: ProgressEvent,
    /// Optimizer steps done so far (including earlier, resumed runs).
    pub step: usize,
    /// Target step count.
    pub steps: usize,
    /// Training loss of the last step.
    pub loss: f32,
    /// Mean training loss since the previous report.
    pub mean_loss: f32,
    /// Latest validation loss (EMA weights), if any.
    pub val_loss: Option<f32>,
    /// Steps per second in this run.
    pub steps_per_s: f64,
    /// Wall time of this run, seconds.
    pub elapsed_s: f64,
}

/// Errors of training.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    /// The training data is unusable.
    #[error("training data: {reason}")]
    Data {
        /// What is wrong.
        reason: String,
    },
    /// The configuration does not fit the data or itself.
    #[error("training config: {field}: {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// BPS encoding failed.
    #[error("bps: {0}")]
    Bps(#[from] crate::bps::BpsError),
    /// Statistics could not be computed or applied.
    #[error("statistics: {0}")]
    Stats(#[from] crate::normalize::NormalizeError),
    /// A checkpoint file could not be read or written.
    #[error("checkpoint {}: {message}", path.display())]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// A dataset folder could not be loaded.
    #[error("dataset: {0}")]
    Dataset(#[from] crate::data::DataError),
    /// Writing the model bundle failed.
    #[error("bundle: {0}")]
    Bundle(#[from] crate::bundle::BundleError),
}
