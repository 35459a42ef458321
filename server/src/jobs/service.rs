//! [`JobService`]: what the `/v1/jobs` handlers call — submit (with
//! idempotency keys and per-tenant queue caps), read, list, cancel, and find
//! output files.

use std::sync::Arc;

use crate::api::{CreateJobRequest, JobList, JobListQuery, JobResponse, JobState, OutputFormat};
use crate::auth::{Tenant, sha256_hex};
use crate::config::{LimitsConfig, QueueConfig};
use crate::db::{self, BeginLocked, Db, DbRow};
use crate::error::AppError;
use crate::jobs::live::{LiveJobs, StopReason};
use crate::jobs::queue::Enqueue;
use crate::jobs::rows::{self, JOB_COLUMNS, JobRow, OutputRow, StoredProgress};
use crate::jobs::runner::JobRunner;
use crate::jobs::spec::{JobSpec, check_capture_fits};
use crate::with_db;

/// Longest accepted `Idempotency-Key`, characters.
const MAX_IDEMPOTENCY_KEY_LEN: usize = 255;

/// The outcome of a submit.
#[derive(Debug, Clone, PartialEq)]
pub struct Submitted {
    /// The job.
    pub job: JobResponse,
    /// False when an earlier request with the same idempotency key made it.
    pub created: bool,
}

/// What a cancel request did.
#[derive(Debug, Clone, PartialEq)]
pub struct CancelOutcome {
    /// The job after the request.
    pub job: JobResponse,
    /// True when the job is canceled already; false when a running job was
    /// asked to stop and will reach `canceled` shortly.
    pub done: bool,
}

/// Job operations on behalf of tenants.
pub struct JobService {
    db: Db,
    live: Arc<LiveJobs>,
    runner: Arc<dyn JobRunner>,
    limits: LimitsConfig,
    queue: QueueConfig,
}

impl JobService {
    /// A service over `db`, validating models with `runner`.
    pub fn new(
        db: Db,
        live: Arc<LiveJobs>,
        runner: Arc<dyn JobRunner>,
        limits: LimitsConfig,
        queue: QueueConfig,
    ) -> Self {
        Self {
            db,
            live,
            runner,
            limits,
            queue,
        }
    }

    /// The registry of running jobs.
    pub fn live(&self) -> &Arc<LiveJobs> {
        &self.live
    }

    /// Validates and queues a job. With an idempotency key, a repeat of the
    /// same request returns the first job; the same key with a different
    /// request is refused.
    pub async fn submit(
        &self,
        tenant: &Tenant,
        req: CreateJobRequest,
        idempotency_key: Option<&str>,
    ) -> Result<Submitted, AppError> {
        if let Some(key) = idempotency_key
            && (key.is_empty() || key.len() > MAX_IDEMPOTENCY_KEY_LEN)
        {
            return Err(AppError::bad_request(
                "invalid_idempotency_key",
                format!("Idempotency-Key must be 1–{MAX_IDEMPOTENCY_KEY_LEN} characters"),
            ));
        }
        let request_hash = sha256_hex(&serde_json::to_vec(&req).map_err(AppError::internal)?);
        let spec =
            JobSpec::from_request(&req, &self.limits, |m| self.runner.model(m), random_seed()?)?;
        let ulid = db::new_ulid();
        let id = format!("job_{ulid}");
        let now = db::now_ms();
        let spec_json = serde_json::to_string(&spec).map_err(AppError::internal)?;
        let progress_json =
            serde_json::to_string(&StoredProgress::queued()).map_err(AppError::internal)?;
        with_db!(&self.db, pool => {
            // Locked per tenant: the key lookup, the quota count and the
            // insert must see one consistent database, also under concurrent
            // submits from several API processes.
            let mut tx = pool.begin_locked(&tenant.0).await?;
            if let Some(key) = idempotency_key {
                let earlier = sqlx::query(
                    "SELECT request_sha256, job_id FROM idempotency_keys WHERE tenant = $1 AND key = $2",
                )
                .bind(&tenant.0)
                .bind(key)
                .fetch_optional(&mut *tx)
                .await?;
                if let Some(earlier) = earlier {
                    let hash = earlier.text("request_sha256")?;
                    let job_id = earlier.text("job_id")?;
                    tx.rollback().await?;
                    if hash != request_hash {
                        return Err(AppError::unprocessable(
                            "idempotency_key_reused",
                            "this Idempotency-Key was used with a different request",
                        ));
                    }
                    let job = self.get(tenant, &job_id).await?;
                    return Ok(Submitted {
                        job,
                        created: false,
                    });
                }
            }
            let report: Option<String> =
                sqlx::query_scalar("SELECT report_json FROM captures WHERE id = $1 AND tenant = $2")
                    .bind(&req.capture_id)
                    .bind(&tenant.0)
                    .fetch_optional(&mut *tx)
                    .await?;
            let Some(report) = report else {
                return Err(AppError::not_found(
                    "capture_not_found",
                    format!("no capture {}", req.capture_id),
                ));
            };
            let report: serde_json::Value =
                serde_json::from_str(&report).map_err(AppError::internal)?;
            check_capture_fits(spec.segment, &report)?;
            let queued: i64 = sqlx::query_scalar(
                "SELECT COUNT(*) FROM synthesis_jobs WHERE tenant = $1 AND state = 'queued'",
            )
            .bind(&tenant.0)
            .fetch_one(&mut *tx)
            .await?;
            if queued >= i64::from(self.limits.max_queued_jobs_per_tenant) {
                return Err(AppError::TooManyRequests {
                    code: "queue_full",
                    detail: format!(
                        "{queued} jobs are queued for this tenant, the limit is {}",
                        self.limits.max_queued_jobs_per_tenant
                    ),
                    retry_after_s: self.queue.retry_after_s,
                });
            }
            sqlx::query(
                "INSERT INTO synthesis_jobs (id, tenant, capture_id, state, spec_json, progress_json, created_at_ms) \
                 VALUES ($1, $2, $3, 'queued', $4, $5, $6)",
            )
            .bind(&id)
            .bind(&tenant.0)
            .bind(&req.capture_id)
            .bind(&spec_json)
            .bind(&progress_json)
            .bind(now)
            .execute(&mut *tx)
            .await?;
            if let Some(key) = idempotency_key {
                sqlx::query(
                    "INSERT INTO idempotency_keys (tenant, key, request_sha256, job_id, created_at_ms) \
                     VALUES ($1, $2, $3, $4, $5)",
                )
                .bind(&tenant.0)
                .bind(key)
                .bind(&request_hash)
                .bind(&id)
                .bind(now)
                .execute(&mut *tx)
                .await?;
            }
            tx.enqueue(ulid, &id).await?;
            tx.commit().await?;
        });
        self.live.announce(&id, JobState::Queued);
        Ok(Submitted {
            job: self.get(tenant, &id).await?,
            created: true,
        })
    }

    /// The job `id` of `tenant`.
    pub async fn get(&self, tenant: &Tenant, id: &str) -> Result<JobResponse, AppError> {
        let row = rows::load_for_tenant(&self.db, &tenant.0, id).await?;
        self.wire(&row).await
    }

    /// A page of the tenant's jobs, newest first.
    pub async fn list(&self, tenant: &Tenant, query: JobListQuery) -> Result<JobList, AppError> {
        let limit = query.limit.unwrap_or(20);
        if !(1..=100).contains(&limit) {
            return Err(AppError::bad_request(
                "invalid_query",
                format!("limit must be between 1 and 100, got {limit}"),
            ));
        }
        // `CAST(… AS TEXT)`: PostgreSQL must know the parameters' type even
        // when they are NULL.
        let sql = sqlx::AssertSqlSafe(format!(
            "SELECT {JOB_COLUMNS} FROM synthesis_jobs WHERE tenant = $1 \
             AND (CAST($2 AS TEXT) IS NULL OR state = $2) \
             AND (CAST($3 AS TEXT) IS NULL OR id < $3) \
             ORDER BY id DESC LIMIT $4"
        ));
        let rows: Vec<JobRow> = with_db!(&self.db, pool => {
            let rows = sqlx::query(sql)
                .bind(&tenant.0)
                .bind(query.state.map(JobState::as_str))
                .bind(query.after.as_deref())
                .bind(i64::from(limit) + 1)
                .fetch_all(pool)
                .await?;
            rows.iter().map(JobRow::from_row).collect::<Result<_, _>>()?
        });
        let mut items = Vec::with_capacity(rows.len());
        for row in rows.iter().take(limit as usize) {
            items.push(self.wire(row).await?);
        }
        let next_after = (rows.len() > limit as usize)
            .then(|| items.last().map(|j: &JobResponse| j.id.clone()))
            .flatten();
        Ok(JobList { items, next_after })
    }

    /// Cancels a job: a queued job becomes `canceled` at once, a running one
    /// is stopped within one denoising step.
    pub async fn cancel(&self, tenant: &Tenant, id: &str) -> Result<CancelOutcome, AppError> {
        let row = rows::load_for_tenant(&self.db, &tenant.0, id).await?;
        if row.state.is_terminal() {
            return Err(AppError::Conflict {
                code: "job_finished",
                detail: format!("job {id} is already {}", row.state.as_str()),
            });
        }
        let now_canceled = with_db!(&self.db, pool => {
            sqlx::query(
                "UPDATE synthesis_jobs SET cancel_requested = 1 WHERE id = $1 AND tenant = $2",
            )
            .bind(id)
            .bind(&tenant.0)
            .execute(pool)
            .await?;
            sqlx::query(
                "UPDATE synthesis_jobs SET state = 'canceled', finished_at_ms = $1 \
                 WHERE id = $2 AND state = 'queued'",
            )
            .bind(db::now_ms())
            .bind(id)
            .execute(pool)
            .await?
            .rows_affected()
                == 1
        });
        if now_canceled {
            self.live.announce(id, JobState::Canceled);
        } else if let Some(job) = self.live.get(id) {
            job.request_stop(StopReason::Canceled);
        }
        let job = self.get(tenant, id).await?;
        let done = job.state == JobState::Canceled;
        Ok(CancelOutcome { job, done })
    }

    /// The stored file `format`/`sample` of a succeeded job.
    pub async fn output(
        &self,
        tenant: &Tenant,
        id: &str,
        format: &str,
        sample: u32,
    ) -> Result<OutputRow, AppError> {
        let row = rows::load_for_tenant(&self.db, &tenant.0, id).await?;
        let format = OutputFormat::from_ext(format).ok_or_else(|| {
            AppError::not_found(
                "unknown_output_format",
                format!("no output format {format:?}; use json, glb, bvh or npz"),
            )
        })?;
        if row.state != JobState::Succeeded {
            return Err(AppError::Conflict {
                code: "job_not_succeeded",
                detail: format!(
                    "job {id} is {}; outputs exist once it succeeded",
                    row.state.as_str()
                ),
            });
        }
        rows::outputs(&self.db, id)
            .await?
            .into_iter()
            .find(|o| o.format == format && o.sample == sample)
            .ok_or_else(|| {
                AppError::not_found(
                    "output_not_found",
                    format!(
                        "job {id} has no {} output for sample {sample} (samples: {}, formats: {})",
                        format.ext(),
                        row.spec.samples,
                        row.spec
                            .formats
                            .iter()
                            .map(|f| f.ext())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })
    }

    /// The state of a job as clients see it, for SSE.
    pub async fn snapshot(&self, tenant: &Tenant, id: &str) -> Result<JobResponse, AppError> {
        self.get(tenant, id).await
    }

    async fn wire(&self, row: &JobRow) -> Result<JobResponse, AppError> {
        let outputs = if row.state == JobState::Succeeded {
            rows::outputs(&self.db, &row.id).await?
        } else {
            Vec::new()
        };
        let position = rows::queue_position(&self.db, row).await?;
        let live = self.live.get(&row.id).map(|j| j.progress());
        Ok(row.to_wire(outputs, position, live))
    }
}

fn random_seed() -> Result<u64, AppError> {
    let mut bytes = [0u8; 8];
    getrandom::fill(&mut bytes).map_err(|e| AppError::internal(e.to_string()))?;
    Ok(u64::from_le_bytes(bytes))
}
