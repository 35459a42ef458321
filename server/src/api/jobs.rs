//! Wire types of `/v1/jobs`.

use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// Body of `POST /v1/jobs`. Every field but `capture_id` has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateJobRequest {
    /// The capture to animate (`cap_…`), owned by the caller's tenant.
    pub capture_id: String,
    /// Model bundle name.
    #[serde(default = "default_model")]
    #[schema(default = "default")]
    pub model: String,
    /// Diffusion sampler (default: the model's, DDIM-10 for the shipped
    /// model).
    #[serde(default)]
    pub sampler: Option<SamplerName>,
    /// Denoising steps for `ddim` (default: the model's, else 50); `ddpm`
    /// always runs the model's full schedule and ignores this.
    #[serde(default)]
    pub steps: Option<u32>,
    /// Number of motions to draw for the capture.
    #[serde(default = "default_samples")]
    #[schema(default = 1, minimum = 1)]
    pub samples: u32,
    /// Random seed; a random one is chosen (and reported) when absent, so a
    /// job re-run after a crash draws the same motion.
    #[serde(default)]
    pub seed: Option<u64>,
    /// Hand–object contact handling.
    #[serde(default)]
    pub contact_mode: ContactModeName,
    /// Files to produce for every sample (default: all four).
    #[serde(default = "all_formats")]
    pub formats: Vec<OutputFormat>,
    /// Track segment to animate (index into the capture report's
    /// segments); the longest segment when absent.
    #[serde(default)]
    pub segment: Option<u32>,
}

fn default_model() -> String {
    "default".to_owned()
}

fn default_samples() -> u32 {
    1
}

fn all_formats() -> Vec<OutputFormat> {
    OutputFormat::ALL.to_vec()
}

/// Diffusion sampler of a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum SamplerName {
    /// Ancestral sampling over the full schedule (the reference; slow).
    Ddpm,
    /// Deterministic DDIM with `steps` steps (fast).
    Ddim,
}

/// Hand–object contact handling of a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum ContactModeName {
    /// Per-frame contact with hysteresis: palms attach when they reach the
    /// object, release when they leave it, with smooth blending.
    #[default]
    Hysteresis,
    /// The released OMOMO code: a palm attaches at its first contact and
    /// never releases.
    Reference,
    /// No contact constraint: the predicted palm positions as they are.
    Off,
}

/// A file format a job can produce.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, ToSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum OutputFormat {
    /// The motion JSON of `motion-format` (joints, rotations, contacts).
    Json,
    /// Binary glTF: skinned body and the object, animated (y up).
    Glb,
    /// BioVision hierarchy (y up, degrees).
    Bvh,
    /// AMASS-style SMPL npz.
    Npz,
}

impl OutputFormat {
    /// Every format, in a fixed order.
    pub const ALL: [OutputFormat; 4] = [Self::Json, Self::Glb, Self::Bvh, Self::Npz];

    /// The file extension and path segment (`json`, `glb`, `bvh`, `npz`).
    pub fn ext(self) -> &'static str {
        match self {
            Self::Json => "json",
            Self::Glb => "glb",
            Self::Bvh => "bvh",
            Self::Npz => "npz",
        }
    }

    /// The format named by a path segment.
    pub fn from_ext(ext: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.ext() == ext)
    }

    /// The `Content-Type` the file is served with.
    pub fn content_type(self) -> &'static str {
        match self {
            Self::Json => "application/json",
            Self::Glb => "model/gltf-binary",
            Self::Bvh => "application/x-bvh",
            Self::Npz => "application/x-npz",
        }
    }
}

/// Lifecycle state of a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    /// Waiting for a worker.
    Queued,
    /// A worker is running it.
    Running,
    /// Finished; outputs can be downloaded.
    Succeeded,
    /// Finished without outputs; `error` says why.
    Failed,
    /// Stopped on request.
    Canceled,
}

impl JobState {
    /// The lowercase name used on the wire and in the database.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Queued => "queued",
            Self::Running => "running",
            Self::Succeeded => "succeeded",
            Self::Failed => "failed",
            Self::Canceled => "canceled",
        }
    }

    /// Parses [`Self::as_str`].
    pub fn parse(name: &str) -> Option<Self> {
        [
            Self::Queued,
            Self::Running,
            Self::Succeeded,
            Self::Failed,
            Self::Canceled,
        ]
        .into_iter()
        .find(|s| s.as_str() == name)
    }

    /// Whether the job will not change any more.
    pub fn is_terminal(self) -> bool {
        matches!(self, Self::Succeeded | Self::Failed | Self::Canceled)
    }
}

/// The parameters a job runs with, after defaults were applied.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobParameters {
    /// Model bundle name.
    pub model: String,
    /// Sampler.
    pub sampler: SamplerName,
    /// Denoising steps per stage.
    pub steps: u32,
    /// Motions drawn.
    pub samples: u32,
    /// Seed actually used.
    pub seed: u64,
    /// Contact handling.
    pub contact_mode: ContactModeName,
    /// Formats produced per sample.
    pub formats: Vec<OutputFormat>,
    /// Track segment, when one was chosen.
    pub segment: Option<u32>,
}

/// Where a job is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobProgress {
    /// Current stage (`queued`, `loading`, `hands`, `body`, `writing`,
    /// `retrying`, `done`).
    pub stage: String,
    /// Current 120-frame window (0-based).
    pub window: u32,
    /// Windows in the segment.
    pub windows: u32,
    /// Denoising step within the stage.
    pub step: u32,
    /// Denoising steps of the stage.
    pub steps: u32,
    /// Overall completion, 0–100.
    pub percent: f64,
    /// 1-based place in the queue while queued (1 = next to run).
    pub queue_position: Option<u64>,
}

/// Why a job failed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobError {
    /// Stable code, e.g. `job_timeout`, `worker_lost`, `synthesis_failed`.
    pub code: String,
    /// What happened, for people.
    pub message: String,
}

/// One downloadable file of a finished job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct OutputLink {
    /// File format.
    pub format: OutputFormat,
    /// Sample index.
    pub sample: u32,
    /// Path to download it from.
    pub href: String,
    /// Size in bytes.
    pub bytes: u64,
    /// Entity tag (quoted SHA-256 of the content).
    pub etag: String,
}

/// A job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobResponse {
    /// Job id (`job_` + ULID); ids sort by creation time.
    pub id: String,
    /// The capture it animates.
    pub capture_id: String,
    /// Lifecycle state.
    pub state: JobState,
    /// Parameters after defaults.
    pub parameters: JobParameters,
    /// Progress (meaningful while queued or running).
    pub progress: JobProgress,
    /// Set once a cancel was requested.
    pub cancel_requested: bool,
    /// How many times a worker started it (more than 1 after a retry or a
    /// crash).
    pub attempts: u32,
    /// RFC 3339 UTC.
    pub created_at: String,
    /// First start, RFC 3339 UTC.
    pub started_at: Option<String>,
    /// Reaching a terminal state, RFC 3339 UTC.
    pub finished_at: Option<String>,
    /// Why it failed (state `failed`), or the last transient error while it
    /// is being retried.
    pub error: Option<JobError>,
    /// Downloadable files (state `succeeded`).
    pub outputs: Vec<OutputLink>,
}

/// A page of jobs, newest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobList {
    /// Jobs on this page.
    pub items: Vec<JobResponse>,
    /// Pass as `after` to get the next page; absent on the last page.
    pub next_after: Option<String>,
}

/// Query of `GET /v1/jobs`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct JobListQuery {
    /// Only jobs in this state.
    pub state: Option<JobState>,
    /// Page size, 1–100 (default 20).
    pub limit: Option<u32>,
    /// Cursor: the `next_after` of the previous page (a job id); only jobs
    /// older than it are listed.
    pub after: Option<String>,
}

/// Query of `GET /v1/jobs/{id}/outputs/{format}`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct OutputQuery {
    /// Sample index (default 0).
    pub sample: Option<u32>,
}
