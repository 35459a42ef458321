//! The `synthesis_jobs` and `job_outputs` tables: typed rows and the state changes
//! workers make. Every query that a client can reach filters on the tenant.

use serde::{Deserialize, Serialize};

use crate::api::{JobError, JobProgress, JobResponse, JobState, OutputFormat, OutputLink};
use crate::db::{self, Db, DbRow};
use crate::error::AppError;
use crate::jobs::spec::JobSpec;
use crate::with_db;

/// Columns of [`JobRow`], in the order [`JobRow::from_row`] reads them.
pub const JOB_COLUMNS: &str = "id, tenant, capture_id, state, spec_json, progress_json, \
     cancel_requested, attempts, error_code, error_message, created_at_ms, started_at_ms, \
     finished_at_ms";

/// Progress as stored in `synthesis_jobs.progress_json` (a database schema).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredProgress {
    /// Stage name.
    pub stage: String,
    /// Window, 0-based.
    pub window: u32,
    /// Windows.
    pub windows: u32,
    /// Step in the stage.
    pub step: u32,
    /// Steps in the stage.
    pub steps: u32,
    /// 0–100.
    pub percent: f64,
}

impl StoredProgress {
    /// Progress of a job nobody started.
    pub fn queued() -> Self {
        Self {
            stage: "queued".into(),
            window: 0,
            windows: 0,
            step: 0,
            steps: 0,
            percent: 0.0,
        }
    }

    /// The wire form, with the queue position when queued.
    pub fn to_wire(&self, queue_position: Option<u64>) -> JobProgress {
        JobProgress {
            stage: self.stage.clone(),
            window: self.window,
            windows: self.windows,
            step: self.step,
            steps: self.steps,
            percent: self.percent,
            queue_position,
        }
    }

    /// From the wire form (live progress of a running job).
    pub fn from_wire(p: &JobProgress) -> Self {
        Self {
            stage: p.stage.clone(),
            window: p.window,
            windows: p.windows,
            step: p.step,
            steps: p.steps,
            percent: p.percent,
        }
    }
}

/// One row of `synthesis_jobs`.
#[derive(Debug, Clone, PartialEq)]
pub struct JobRow {
    /// `job_…`.
    pub id: String,
    /// Owner.
    pub tenant: String,
    /// `cap_…`.
    pub capture_id: String,
    /// State.
    pub state: JobState,
    /// Parameters.
    pub spec: JobSpec,
    /// Last stored progress.
    pub progress: StoredProgress,
    /// A client asked to cancel.
    pub cancel_requested: bool,
    /// Runs started.
    pub attempts: u32,
    /// Failure (or last transient error), code and message.
    pub error: Option<(String, String)>,
    /// Creation, ms since the epoch.
    pub created_at_ms: i64,
    /// First start.
    pub started_at_ms: Option<i64>,
    /// Terminal state reached.
    pub finished_at_ms: Option<i64>,
}

impl JobRow {
    /// Reads a row selected with [`JOB_COLUMNS`].
    pub fn from_row(row: &impl DbRow) -> Result<Self, AppError> {
        let state = row.text("state")?;
        let spec = row.text("spec_json")?;
        let progress = row.opt_text("progress_json")?;
        let code = row.opt_text("error_code")?;
        let message = row.opt_text("error_message")?;
        Ok(Self {
            id: row.text("id")?,
            tenant: row.text("tenant")?,
            capture_id: row.text("capture_id")?,
            state: JobState::parse(&state)
                .ok_or_else(|| AppError::internal(format!("job row has state {state:?}")))?,
            spec: serde_json::from_str(&spec).map_err(AppError::internal)?,
            progress: match progress {
                Some(p) => serde_json::from_str(&p).map_err(AppError::internal)?,
                None => StoredProgress::queued(),
            },
            cancel_requested: row.int("cancel_requested")? != 0,
            attempts: row.int("attempts")? as u32,
            error: code.zip(message),
            created_at_ms: row.int("created_at_ms")?,
            started_at_ms: row.opt_int("started_at_ms")?,
            finished_at_ms: row.opt_int("finished_at_ms")?,
        })
    }

    /// The wire form, given its outputs, queue position and (when running
    /// here) live progress.
    pub fn to_wire(
        &self,
        outputs: Vec<OutputRow>,
        queue_position: Option<u64>,
        live: Option<JobProgress>,
    ) -> JobResponse {
        let progress = match live {
            Some(p) if self.state == JobState::Running => p,
            _ => self.progress.to_wire(queue_position),
        };
        JobResponse {
            id: self.id.clone(),
            capture_id: self.capture_id.clone(),
            state: self.state,
            parameters: self.spec.parameters(),
            progress,
            cancel_requested: self.cancel_requested,
            attempts: self.attempts,
            created_at: db::rfc3339(self.created_at_ms),
            started_at: self.started_at_ms.map(db::rfc3339),
            finished_at: self.finished_at_ms.map(db::rfc3339),
            error: self.error.as_ref().map(|(code, message)| JobError {
                code: code.clone(),
                message: message.clone(),
            }),
            outputs: outputs
                .into_iter()
                .map(|o| OutputLink {
                    href: format!(
                        "/v1/jobs/{}/outputs/{}?sample={}",
                        self.id,
                        o.format.ext(),
                        o.sample
                    ),
                    format: o.format,
                    sample: o.sample,
                    bytes: o.bytes,
                    etag: format!("\"{}\"", o.sha256),
                })
                .collect(),
        }
    }
}

/// One row of `job_outputs`.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputRow {
    /// Format.
    pub format: OutputFormat,
    /// Sample.
    pub sample: u32,
    /// Object store key.
    pub object_key: String,
    /// Size.
    pub bytes: u64,
    /// Hex SHA-256 of the content.
    pub sha256: String,
}

/// The job `id` of `tenant`, or 404.
pub async fn load_for_tenant(db: &Db, tenant: &str, id: &str) -> Result<JobRow, AppError> {
    let sql = sqlx::AssertSqlSafe(format!(
        "SELECT {JOB_COLUMNS} FROM synthesis_jobs WHERE id = $1 AND tenant = $2"
    ));
    with_db!(db, pool => {
        let row = sqlx::query(sql)
            .bind(id)
            .bind(tenant)
            .fetch_optional(pool)
            .await?
            .ok_or_else(|| AppError::not_found("job_not_found", format!("no job {id}")))?;
        JobRow::from_row(&row)
    })
}

/// The job `id` whoever owns it (workers only).
pub async fn load(db: &Db, id: &str) -> Result<Option<JobRow>, AppError> {
    let sql = sqlx::AssertSqlSafe(format!(
        "SELECT {JOB_COLUMNS} FROM synthesis_jobs WHERE id = $1"
    ));
    with_db!(db, pool => match sqlx::query(sql).bind(id).fetch_optional(pool).await? {
        Some(row) => Ok(Some(JobRow::from_row(&row)?)),
        None => Ok(None),
    })
}

/// The outputs of job `id`, by format then sample.
pub async fn outputs(db: &Db, id: &str) -> Result<Vec<OutputRow>, AppError> {
    const SQL: &str = "SELECT format, sample, object_key, bytes, sha256 FROM job_outputs \
         WHERE job_id = $1 ORDER BY sample, format";
    with_db!(db, pool => {
        let rows = sqlx::query(SQL).bind(id).fetch_all(pool).await?;
        rows.iter().map(output_from_row).collect()
    })
}

fn output_from_row(row: &impl DbRow) -> Result<OutputRow, AppError> {
    let format = row.text("format")?;
    Ok(OutputRow {
        format: OutputFormat::from_ext(&format)
            .ok_or_else(|| AppError::internal(format!("output format {format:?}")))?,
        sample: row.int("sample")? as u32,
        object_key: row.text("object_key")?,
        bytes: row.int("bytes")? as u64,
        sha256: row.text("sha256")?,
    })
}

/// 1-based position among all queued jobs (in run order), if queued.
pub async fn queue_position(db: &Db, row: &JobRow) -> Result<Option<u64>, AppError> {
    if row.state != JobState::Queued {
        return Ok(None);
    }
    const SQL: &str = "SELECT COUNT(*) FROM synthesis_jobs WHERE state = 'queued' AND id <= $1";
    let ahead: i64 =
        with_db!(db, pool => sqlx::query_scalar(SQL).bind(&row.id).fetch_one(pool).await?);
    Ok(Some(ahead.max(1) as u64))
}

/// Jobs per state, for `/metrics`.
pub async fn counts_by_state(db: &Db) -> Result<Vec<(&'static str, u64)>, AppError> {
    const SQL: &str = "SELECT state, COUNT(*) AS n FROM synthesis_jobs GROUP BY state";
    let rows: Vec<(String, i64)> = with_db!(db, pool => sqlx::query_as(SQL).fetch_all(pool).await?);
    let mut counts: Vec<(&'static str, u64)> = [
        JobState::Queued,
        JobState::Running,
        JobState::Succeeded,
        JobState::Failed,
        JobState::Canceled,
    ]
    .into_iter()
    .map(|s| (s.as_str(), 0))
    .collect();
    for (state, n) in rows {
        if let Some(slot) = counts.iter_mut().find(|(s, _)| *s == state) {
            slot.1 = n as u64;
        }
    }
    Ok(counts)
}
