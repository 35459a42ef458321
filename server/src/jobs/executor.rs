//! [`Executor`]: runs one queued job — load, ingest, synthesize on a
//! blocking thread, store outputs — and records every outcome in `synthesis_jobs`.
//!
//! The run itself is a detached tokio task: if the queue's future is
//! dropped (its worker lost the database), the run still finishes and
//! records its result, and the registry in [`LiveJobs`] keeps a re-delivered
//! copy of the task from starting a second run until it has.

use std::sync::Arc;
use std::time::{Duration, Instant};

use apalis::prelude::BoxDynError;
use tracing::Instrument;

use crate::api::{JobProgress, JobState};
use crate::captures::{self, ingest};
use crate::config::{LimitsConfig, QueueConfig};
use crate::db::{self, Db};
use crate::jobs::live::{LiveJob, LiveJobs, StopReason};
use crate::jobs::queue::{self, Interrupted, TransientFailure};
use crate::jobs::rows::{self, JobRow, StoredProgress};
use crate::jobs::runner::{JobRunner, RunError, RunInput, RunOutput, RunProgress};
use crate::metrics::Metrics;
use crate::store::BlobStore;
use crate::with_db;

/// How often a running job's progress is written to the database and its
/// run lease renewed.
const PERSIST_EVERY: Duration = Duration::from_secs(1);

/// How often a running job's `cancel_requested` flag is read back, for
/// cancels made through another process (an API node).
const CANCEL_POLL_EVERY: Duration = Duration::from_millis(200);

/// Least time between two progress events of one job.
const EVENT_EVERY: Duration = Duration::from_millis(100);

/// How a run ended, before it is written down.
enum Outcome {
    Succeeded(Vec<RunOutput>),
    Failed { code: &'static str, message: String },
    Canceled,
    Transient { code: &'static str, message: String },
    Interrupted,
}

/// Everything a job run needs; shared by all runs of the process.
pub struct Executor {
    /// The database.
    pub db: Db,
    /// This process's name in run leases (`synthesis_jobs.run_owner`).
    pub owner: String,
    /// Uploads and outputs.
    pub store: BlobStore,
    /// Running jobs of this process.
    pub live: Arc<LiveJobs>,
    /// The model.
    pub runner: Arc<dyn JobRunner>,
    /// Counters.
    pub metrics: Arc<Metrics>,
    /// Retry and timeout settings.
    pub queue: QueueConfig,
    /// Ingestion caps (re-applied when a stored capture is read back).
    pub limits: LimitsConfig,
}

impl Executor {
    /// Runs job `job_id`; `attempt` is the queue's attempt number (1 on the
    /// first run). Errors ask the queue to retry ([`TransientFailure`]) or to
    /// keep the task for the next start ([`Interrupted`]).
    pub async fn run(self: &Arc<Self>, job_id: &str, attempt: usize) -> Result<(), BoxDynError> {
        loop {
            let this = self.clone();
            let id = job_id.to_owned();
            let handle = tokio::spawn(async move { this.run_detached(&id, attempt).await });
            match handle.await {
                Ok(Ok(Some(()))) => return Ok(()),
                Ok(Ok(None)) => {
                    // Another run of this job is in flight here; wait for it
                    // to end, then look at the job again.
                    tokio::time::sleep(Duration::from_millis(200)).await;
                }
                Ok(Err(e)) => return Err(e),
                Err(join) => {
                    return Err(Box::new(TransientFailure {
                        job_id: job_id.to_owned(),
                        message: format!("job task ended abnormally: {join}"),
                    }));
                }
            }
        }
    }

    /// `Ok(None)`: the job is already running in this process.
    async fn run_detached(&self, job_id: &str, attempt: usize) -> Result<Option<()>, BoxDynError> {
        let transient = |message: String| -> BoxDynError {
            Box::new(TransientFailure {
                job_id: job_id.to_owned(),
                message,
            })
        };
        let row = match rows::load(&self.db, job_id).await {
            Ok(Some(row)) => row,
            Ok(None) => return Ok(Some(())),
            Err(e) => return Err(transient(e.to_string())),
        };
        if row.state.is_terminal() {
            return Ok(Some(()));
        }
        let Some(guard) = self.live.start(job_id, row.progress.to_wire(None)) else {
            return Ok(None);
        };
        let job = guard.job.clone();
        if row.cancel_requested {
            self.finish(&row, Outcome::Canceled, Duration::ZERO)
                .await
                .map_err(|e| transient(e.to_string()))?;
            return Ok(Some(()));
        }
        let max_starts = 1 + self.queue.retries as u32 + self.queue.max_restarts;
        if row.attempts >= max_starts {
            let outcome = Outcome::Failed {
                code: "worker_lost",
                message: format!(
                    "the job was started {} times and no run finished (crashes or lost leases)",
                    row.attempts
                ),
            };
            self.finish(&row, outcome, Duration::ZERO)
                .await
                .map_err(|e| transient(e.to_string()))?;
            return Ok(Some(()));
        }
        // The claim: a job runs only where it is queued, or running under a
        // lease that this process holds or that has expired (its worker
        // died). SQLite has one process, so any other owner is dead.
        let now = db::now_ms();
        let lease_cutoff = match self.db {
            Db::Sqlite(_) => i64::MAX,
            Db::Postgres(_) => now - queue::run_lease(&self.queue).as_millis() as i64,
        };
        let started = with_db!(&self.db, pool => sqlx::query(
            "UPDATE synthesis_jobs SET state = 'running', attempts = attempts + 1, \
             started_at_ms = COALESCE(started_at_ms, $1), run_owner = $3, run_seen_ms = $1 \
             WHERE id = $2 AND cancel_requested = 0 AND (state = 'queued' OR (state = 'running' \
             AND (run_owner IS NULL OR run_owner = $3 OR run_seen_ms IS NULL OR run_seen_ms < $4)))",
        )
        .bind(now)
        .bind(job_id)
        .bind(&self.owner)
        .bind(lease_cutoff)
        .execute(pool)
        .await
        .map(|r| r.rows_affected()))
        .map_err(|e| transient(e.to_string()))?;
        if started == 0 {
            return match rows::load(&self.db, job_id).await {
                // Another live process runs it: leave the task for later, in
                // case that process dies before it finishes.
                Ok(Some(current))
                    if current.state == JobState::Running && !current.cancel_requested =>
                {
                    Err(transient(format!(
                        "job {job_id} is running in another worker process"
                    )))
                }
                // Canceled or finished between the read and the update.
                _ => Ok(Some(())),
            };
        }
        self.metrics.record_job_start();
        self.live.announce(job_id, JobState::Running);
        let span = tracing::info_span!("job", id = job_id, attempt);
        let t0 = Instant::now();
        let mut outcome = self.execute(&row, &job).instrument(span).await;
        if let Outcome::Succeeded(outputs) = &outcome
            && let Err(e) = self.store_outputs(&row, outputs).await
        {
            outcome = Outcome::Transient {
                code: "storage_unavailable",
                message: format!("storing outputs: {e}"),
            };
        }
        let final_attempt = attempt > self.queue.retries;
        let outcome = match outcome {
            Outcome::Transient { code, message } if final_attempt => Outcome::Failed {
                code,
                message: format!("{message} (gave up after {attempt} attempts)"),
            },
            other => other,
        };
        let result = match &outcome {
            Outcome::Transient { message, .. } => Err(transient(message.clone())),
            Outcome::Interrupted => Err(Box::new(Interrupted {
                job_id: job_id.to_owned(),
            }) as BoxDynError),
            _ => Ok(Some(())),
        };
        self.finish_retrying(&row, outcome, t0.elapsed())
            .await
            .map_err(|e| transient(e.to_string()))?;
        drop(guard);
        result
    }

    async fn execute(&self, row: &JobRow, job: &Arc<LiveJob>) -> Outcome {
        self.report(row, job, "loading", 0.0);
        let files = match captures::load_files(&self.db, &self.store, &row.capture_id).await {
            Ok(Some(files)) => files,
            Ok(None) => {
                return Outcome::Failed {
                    code: "capture_deleted",
                    message: format!("capture {} was deleted", row.capture_id),
                };
            }
            Err(e) => {
                return Outcome::Transient {
                    code: "storage_unavailable",
                    message: format!("reading capture {}: {e}", row.capture_id),
                };
            }
        };
        let limits = self.limits.clone();
        let runner = self.runner.clone();
        let spec = row.spec.clone();
        let job_id = row.id.clone();
        let live = self.live.clone();
        let run_job = job.clone();
        let span = tracing::Span::current();
        let handle = tokio::task::spawn_blocking(move || {
            let _span = span.enter();
            let ingested = ingest::ingest(&files, &limits).map_err(|e| RunError::Permanent {
                code: "capture_unreadable",
                message: e.to_string(),
            })?;
            let mut last_event = Instant::now() - EVENT_EVERY;
            let mut last_stage = "";
            let mut on_progress = |p: RunProgress| {
                let due = last_event.elapsed() >= EVENT_EVERY
                    || p.stage != last_stage
                    || p.step == p.steps;
                if due {
                    last_event = Instant::now();
                    last_stage = p.stage;
                    live.report(&job_id, &run_job, wire_progress(&p));
                }
            };
            let input = RunInput {
                job_id: &job_id,
                track: &ingested.track,
                mesh: &ingested.mesh,
                spec: &spec,
            };
            runner.run(input, &mut on_progress, &run_job.stop)
        });
        let result = self.supervise(row, job, handle).await;
        match result {
            Ok(Ok(outputs)) => Outcome::Succeeded(outputs),
            Ok(Err(RunError::Stopped)) => match job.stop_reason() {
                StopReason::Canceled => Outcome::Canceled,
                StopReason::Timeout => Outcome::Failed {
                    code: "job_timeout",
                    message: format!("the job ran longer than {} s", self.queue.job_timeout_s),
                },
                StopReason::Shutdown => Outcome::Interrupted,
                StopReason::None => Outcome::Failed {
                    code: "synthesis_failed",
                    message: "the model stopped without being asked to".into(),
                },
            },
            Ok(Err(RunError::Permanent { code, message })) => Outcome::Failed { code, message },
            Ok(Err(RunError::Transient { code, message })) => Outcome::Transient { code, message },
            Err(join) => Outcome::Failed {
                code: "internal_error",
                message: if join.is_panic() {
                    "the synthesis crashed (panic); see the server log".into()
                } else {
                    "the synthesis thread was lost".into()
                },
            },
        }
    }

    /// Waits for the blocking run, enforcing the time limit, persisting
    /// progress and noticing cancel requests made through the database.
    async fn supervise<T>(
        &self,
        row: &JobRow,
        job: &Arc<LiveJob>,
        mut handle: tokio::task::JoinHandle<T>,
    ) -> Result<T, tokio::task::JoinError> {
        let deadline = tokio::time::sleep(Duration::from_secs(self.queue.job_timeout_s));
        tokio::pin!(deadline);
        let mut tick = tokio::time::interval(CANCEL_POLL_EVERY);
        let mut last_persist: Option<Instant> = None;
        let mut timed_out = false;
        loop {
            tokio::select! {
                result = &mut handle => return result,
                _ = &mut deadline, if !timed_out => {
                    timed_out = true;
                    job.request_stop(StopReason::Timeout);
                }
                _ = tick.tick() => {
                    let cancel = if last_persist.is_none_or(|t| t.elapsed() >= PERSIST_EVERY) {
                        last_persist = Some(Instant::now());
                        self.persist_progress(row, job).await
                    } else {
                        const SQL: &str = "SELECT cancel_requested FROM synthesis_jobs WHERE id = $1";
                        with_db!(&self.db, pool => sqlx::query_scalar(SQL)
                            .bind(&row.id)
                            .fetch_optional(pool)
                            .await)
                    };
                    match cancel {
                        Ok(Some(1)) => job.request_stop(StopReason::Canceled),
                        Ok(Some(_)) => {}
                        Ok(None) => tracing::warn!(job = %row.id, "the run lease was taken over by another worker"),
                        Err(e) => tracing::debug!(job = %row.id, error = %e, "progress not persisted"),
                    }
                }
            }
        }
    }

    /// Persists progress and renews the run lease; returns the job's
    /// `cancel_requested` (`None`: this process no longer holds the lease).
    async fn persist_progress(
        &self,
        row: &JobRow,
        job: &LiveJob,
    ) -> Result<Option<i64>, sqlx::Error> {
        let progress = StoredProgress::from_wire(&job.progress());
        let progress = serde_json::to_string(&progress).unwrap_or_default();
        const SQL: &str = "UPDATE synthesis_jobs SET progress_json = $1, run_seen_ms = $2 \
                           WHERE id = $3 AND run_owner = $4 RETURNING cancel_requested";
        with_db!(&self.db, pool => sqlx::query_scalar(SQL)
            .bind(&progress)
            .bind(db::now_ms())
            .bind(&row.id)
            .bind(&self.owner)
            .fetch_optional(pool)
            .await)
    }

    fn report(&self, row: &JobRow, job: &LiveJob, stage: &'static str, fraction: f64) {
        let p = RunProgress {
            stage,
            window: 0,
            windows: 0,
            step: 0,
            steps: 0,
            fraction,
        };
        self.live.report(&row.id, job, wire_progress(&p));
    }

    /// [`Self::finish`], retried with backoff for up to a minute: a
    /// database that restarts while a job ends does not cost the run.
    async fn finish_retrying(
        &self,
        row: &JobRow,
        outcome: Outcome,
        ran: Duration,
    ) -> Result<(), sqlx::Error> {
        let give_up = Instant::now() + Duration::from_secs(60);
        let mut delay = Duration::from_millis(200);
        loop {
            match self.finish_ref(row, &outcome, ran).await {
                Ok(()) => return Ok(()),
                Err(e) if Instant::now() + delay < give_up => {
                    tracing::warn!(job = %row.id, error = %e, "recording the outcome failed; retrying");
                    tokio::time::sleep(delay).await;
                    delay = (delay * 2).min(Duration::from_secs(5));
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// Writes the outcome (and outputs) of a run.
    async fn finish(
        &self,
        row: &JobRow,
        outcome: Outcome,
        ran: Duration,
    ) -> Result<(), sqlx::Error> {
        self.finish_ref(row, &outcome, ran).await
    }

    async fn finish_ref(
        &self,
        row: &JobRow,
        outcome: &Outcome,
        ran: Duration,
    ) -> Result<(), sqlx::Error> {
        let now = db::now_ms();
        // A job that ends early keeps the progress it had when it stopped
        // (the live report; the row still holds where it was before it ran).
        let stopped_at = || {
            self.live
                .get(&row.id)
                .map(|job| StoredProgress::from_wire(&job.progress()))
                .unwrap_or_else(|| row.progress.clone())
        };
        let (state, code, message, progress) = match outcome {
            Outcome::Succeeded(_) => (
                JobState::Succeeded,
                None,
                None,
                done_progress("done", 100.0),
            ),
            Outcome::Failed { code, message } => (
                JobState::Failed,
                Some(*code),
                Some(message.clone()),
                stopped_at(),
            ),
            Outcome::Canceled => (JobState::Canceled, None, None, stopped_at()),
            Outcome::Transient { code, message } => (
                JobState::Queued,
                Some(*code),
                Some(message.clone()),
                done_progress("retrying", 0.0),
            ),
            Outcome::Interrupted => (JobState::Queued, None, None, StoredProgress::queued()),
        };
        let finished_at = state.is_terminal().then_some(now);
        let progress = serde_json::to_string(&progress).unwrap_or_default();
        with_db!(&self.db, pool => {
            let mut tx = pool.begin().await?;
            if let Outcome::Succeeded(outputs) = outcome {
                for o in outputs {
                    let key = BlobStore::output_key(&row.id, o.sample, o.format);
                    sqlx::query(
                        "INSERT INTO job_outputs (job_id, format, sample, object_key, bytes, sha256) \
                         VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (job_id, format, sample) DO UPDATE \
                         SET object_key = excluded.object_key, bytes = excluded.bytes, sha256 = excluded.sha256",
                    )
                    .bind(&row.id)
                    .bind(o.format.ext())
                    .bind(i64::from(o.sample))
                    .bind(key.as_ref())
                    .bind(o.bytes.len() as i64)
                    .bind(crate::auth::sha256_hex(&o.bytes))
                    .execute(&mut *tx)
                    .await?;
                }
            }
            sqlx::query(
                "UPDATE synthesis_jobs SET state = $1, error_code = COALESCE($2, error_code), \
                 error_message = COALESCE($3, error_message), progress_json = $4, finished_at_ms = $5, \
                 run_owner = NULL \
                 WHERE id = $6 AND state NOT IN ('succeeded', 'failed', 'canceled')",
            )
            .bind(state.as_str())
            .bind(code)
            .bind(message.as_deref())
            .bind(&progress)
            .bind(finished_at)
            .bind(&row.id)
            .execute(&mut *tx)
            .await?;
            if state == JobState::Succeeded {
                // A success clears the transient error of an earlier attempt.
                sqlx::query(
                    "UPDATE synthesis_jobs SET error_code = NULL, error_message = NULL WHERE id = $1",
                )
                .bind(&row.id)
                .execute(&mut *tx)
                .await?;
            }
            tx.commit().await?;
        });
        if state.is_terminal() {
            self.metrics.record_job(state.as_str(), ran);
        }
        self.live.announce(&row.id, state);
        Ok(())
    }

    async fn store_outputs(
        &self,
        row: &JobRow,
        outputs: &[RunOutput],
    ) -> Result<(), object_store::Error> {
        for o in outputs {
            let key = BlobStore::output_key(&row.id, o.sample, o.format);
            self.store
                .put(&key, bytes::Bytes::from(o.bytes.clone()))
                .await?;
        }
        Ok(())
    }
}

fn done_progress(stage: &str, percent: f64) -> StoredProgress {
    StoredProgress {
        stage: stage.into(),
        percent,
        ..StoredProgress::queued()
    }
}

fn wire_progress(p: &RunProgress) -> JobProgress {
    JobProgress {
        stage: p.stage.to_owned(),
        window: p.window,
        windows: p.windows,
        step: p.step,
        steps: p.steps,
        percent: (p.fraction.clamp(0.0, 1.0) * 1000.0).round() / 10.0,
        queue_position: None,
    }
}
