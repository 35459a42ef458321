//! [`JobRunner`]: the one seam between the queue and the work a job does.
//!
//! The queue, retries, timeouts, cancellation and storage know nothing of
//! diffusion: they hand a runner an ingested capture and the job's
//! parameters on a blocking thread, and store the files it returns. The
//! production runner is [`crate::synthesis::OmomoRunner`] (the OMOMO
//! pipeline plus the `motion-format` writers).

use std::sync::atomic::AtomicBool;

use capture_format::{ObjectMesh, ObjectTrack};

use crate::api::{OutputFormat, SamplerName};
use crate::jobs::spec::JobSpec;

/// Everything a run needs, already in memory.
#[derive(Debug)]
pub struct RunInput<'a> {
    /// Job id, for logs and file metadata.
    pub job_id: &'a str,
    /// The capture's object motion (internal frame, 30 fps).
    pub track: &'a ObjectTrack,
    /// The object's mesh.
    pub mesh: &'a ObjectMesh,
    /// Parameters after defaults.
    pub spec: &'a JobSpec,
}

/// One progress report from a running job.
#[derive(Debug, Clone, PartialEq)]
pub struct RunProgress {
    /// Stage name (`loading`, `hands`, `body`, `writing`).
    pub stage: &'static str,
    /// Current window, 0-based.
    pub window: u32,
    /// Windows in the segment.
    pub windows: u32,
    /// Step within the stage.
    pub step: u32,
    /// Steps of the stage.
    pub steps: u32,
    /// Overall completion in [0, 1].
    pub fraction: f64,
}

/// One file a run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutput {
    /// Sample index.
    pub sample: u32,
    /// Format.
    pub format: OutputFormat,
    /// File content.
    pub bytes: Vec<u8>,
}

/// How a run ended without outputs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// The cancel flag was seen; the run stopped early.
    #[error("the run was stopped")]
    Stopped,
    /// Retrying cannot help (bad input, an unsupported parameter).
    #[error("{message}")]
    Permanent {
        /// Stable code for the job's `error.code`.
        code: &'static str,
        /// What went wrong.
        message: String,
    },
    /// Retrying may help (a model file that could not be read).
    #[error("{message}")]
    Transient {
        /// Stable code for the job's `error.code`.
        code: &'static str,
        /// What went wrong.
        message: String,
    },
}

/// What a model bundle offers, for validating job requests.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelInfo {
    /// Steps of the full DDPM schedule (what `ddpm` runs, the most `ddim`
    /// may ask for).
    pub schedule_steps: u32,
    /// The sampler used when a request names none.
    pub default_sampler: SamplerName,
    /// DDIM steps used when a request names none.
    pub default_ddim_steps: u32,
}

/// Why [`JobRunner::model`] found no usable model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModelLookup {
    /// No model has this name.
    Unknown,
    /// The model exists but does not load; the text says why.
    Unavailable(String),
}

/// Runs jobs. Implementations are called from blocking threads, several at
/// once when more than one worker is configured.
pub trait JobRunner: Send + Sync + 'static {
    /// The model called `name`: [`ModelLookup::Unknown`] if there is no
    /// such model, [`ModelLookup::Unavailable`] if it exists but cannot be
    /// loaded now.
    fn model(&self, name: &str) -> Result<ModelInfo, ModelLookup>;

    /// Readiness lines for `/readyz`: `Ok(line)` per ready dependency,
    /// `Err(line)` per missing one.
    fn readiness(&self) -> Vec<Result<String, String>>;

    /// Runs one job to completion. Must call `progress` now and then and
    /// return [`RunError::Stopped`] soon (within one denoising step) after
    /// `stop` becomes true.
    fn run(
        &self,
        input: RunInput<'_>,
        progress: &mut dyn FnMut(RunProgress),
        stop: &AtomicBool,
    ) -> Result<Vec<RunOutput>, RunError>;
}
