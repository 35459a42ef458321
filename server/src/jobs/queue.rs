//! The durable queue: apalis 1.0 on its SQLite backend (in the server's
//! database file) or its PostgreSQL backend (shared by many processes).
//!
//! A job is pushed in the same transaction that inserts its `synthesis_jobs` row, with
//! the job's ULID as apalis task id, so a job is queued if and only if it
//! exists. One apalis worker (named [`WORKER_NAME`]) runs up to `workers`
//! tasks at once and heartbeats every `queue.heartbeat_interval_s`.
//!
//! Leases: a task being run is locked by the worker's name. On SQLite the
//! name is fixed ([`WORKER_NAME`]): if the process dies (kill -9), the
//! worker stops heartbeating; when the server starts again, apalis refuses
//! to register the name until one heartbeat period has passed since the last
//! beat (so two live processes can never hold it), then re-queues every task
//! the dead incarnation held, and the job runs again from the start.
//! [`spawn_worker`] retries registration until then, and once registered
//! marks the dead incarnation's `running` jobs queued.
//!
//! On PostgreSQL every process has its own name (host, pid, a ULID), so any
//! number of worker processes share the queue. When one dies, the others'
//! heartbeats re-queue its tasks once it has missed two beats, and a sweep
//! ([`requeue_orphans`], every heartbeat) shows its `running` jobs as queued
//! again once their run lease (`synthesis_jobs.run_seen_ms`, renewed every
//! second by the run) has expired. The run lease is also what keeps a job
//! from running twice: a run starts only by claiming the row (see
//! [`crate::jobs::executor`]).
//!
//! Retries: the executor returns an error only for transient failures;
//! apalis' retry layer runs the task again after an exponential backoff.
//! Permanent failures, cancellations and timeouts are recorded in `synthesis_jobs`
//! and acknowledged as done, so bad input is never retried. A run stopped by
//! shutdown fails with [`Interrupted`], which is excluded from retries and
//! leaves the task to be fetched again on the next start.

use std::sync::Arc;
use std::time::Duration;

use apalis::layers::retry::HasherRng;
use apalis::layers::retry::backoff::{ExponentialBackoffMaker, MakeBackoff};
use apalis::prelude::*;
use apalis_postgres::PostgresStorage;
use apalis_sqlite::SqliteStorage;
use serde::{Deserialize, Serialize};
use sqlx::{Postgres, Sqlite, Transaction};
use tokio::sync::watch;
use tokio::task::JoinHandle;
use ulid::Ulid;

use crate::config::QueueConfig;
use crate::db::{self, Db};
use crate::error::AppError;
use crate::jobs::executor::Executor;
use crate::jobs::live::LiveJobs;

/// apalis queue (its `job_type` column) of synthesis jobs.
pub const QUEUE: &str = "omomo.synthesis";

/// The apalis worker name on SQLite; its heartbeat row is the process's
/// lease.
pub const WORKER_NAME: &str = "omomo-worker";

/// apalis' own attempt cap. It is only a backstop: the executor decides when
/// a job has failed for good (`queue.retries`, `queue.max_restarts`).
const APALIS_MAX_ATTEMPTS: usize = 10_000;

/// The payload of a queued task.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SynthesisTask {
    /// The `synthesis_jobs` row to run.
    pub job_id: String,
}

/// The run was stopped because the server is shutting down; the task stays
/// in the queue for the next start.
#[derive(Debug, thiserror::Error)]
#[error("job {job_id} interrupted by server shutdown")]
pub struct Interrupted {
    /// The job.
    pub job_id: String,
}

/// A failure worth retrying.
#[derive(Debug, thiserror::Error)]
#[error("job {job_id}: {message}")]
pub struct TransientFailure {
    /// The job.
    pub job_id: String,
    /// What failed.
    pub message: String,
}

/// Pushing a job onto the queue inside the transaction that creates it, so
/// that a job is queued if and only if it exists.
pub trait Enqueue {
    /// Queues job `job_id` (whose ULID is `ulid`).
    fn enqueue(
        &mut self,
        ulid: Ulid,
        job_id: &str,
    ) -> impl Future<Output = Result<(), AppError>> + Send;
}

fn task_payload(job_id: &str) -> Result<Vec<u8>, AppError> {
    serde_json::to_vec(&SynthesisTask {
        job_id: job_id.to_owned(),
    })
    .map_err(AppError::internal)
}

impl Enqueue for Transaction<'_, Sqlite> {
    async fn enqueue(&mut self, ulid: Ulid, job_id: &str) -> Result<(), AppError> {
        let task = TaskBuilder::new(task_payload(job_id)?)
            .task_id(TaskId::from_ulid(ulid))
            .max_attempts(APALIS_MAX_ATTEMPTS)
            .idempotency_key(job_id)
            .build();
        apalis_sqlite::queries::push_tasks(&mut **self, QUEUE, &[task])
            .await
            .map_err(AppError::internal)
    }
}

impl Enqueue for Transaction<'_, Postgres> {
    async fn enqueue(&mut self, ulid: Ulid, job_id: &str) -> Result<(), AppError> {
        let task = TaskBuilder::new(task_payload(job_id)?)
            .task_id(TaskId::from_ulid(ulid))
            .max_attempts(APALIS_MAX_ATTEMPTS)
            .idempotency_key(job_id)
            .build();
        apalis_postgres::queries::push_tasks(&mut **self, QUEUE, vec![task])
            .await
            .map_err(AppError::internal)
    }
}

/// The apalis worker name of this process: fixed on SQLite, unique per
/// process on PostgreSQL.
pub fn worker_name(db: &Db) -> String {
    match db {
        Db::Sqlite(_) => WORKER_NAME.to_owned(),
        Db::Postgres(_) => {
            let host = std::fs::read_to_string("/etc/hostname")
                .ok()
                .map(|h| h.trim().to_owned())
                .filter(|h| !h.is_empty())
                .or_else(|| std::env::var("HOSTNAME").ok())
                .unwrap_or_else(|| "host".into());
            format!(
                "{WORKER_NAME}-{host}-{}-{}",
                std::process::id(),
                db::new_ulid()
            )
        }
    }
}

/// Every failure the executor reports is worth a retry except a shutdown.
// apalis' `retry_if` hands the boxed error itself, so the signature is fixed.
#[allow(clippy::borrowed_box)]
fn is_retryable(err: &Box<dyn std::error::Error + Send + Sync + 'static>) -> bool {
    err.downcast_ref::<Interrupted>().is_none()
}

async fn run_task(
    task: SynthesisTask,
    executor: Data<Arc<Executor>>,
    attempt: Attempt,
) -> Result<(), BoxDynError> {
    executor.run(&task.job_id, attempt.current()).await
}

/// Marks `running` jobs as queued that no run of this process holds and,
/// when `lease_cutoff_ms` is given, whose run lease was last renewed before
/// it: their worker died (its task is, or will be, re-queued by apalis).
/// On SQLite (one process) it runs once the worker holds the lease, without
/// a cutoff; on PostgreSQL at every heartbeat.
pub async fn requeue_orphans(
    db: &Db,
    live: &LiveJobs,
    lease_cutoff_ms: Option<i64>,
) -> Result<(), sqlx::Error> {
    let cutoff = lease_cutoff_ms.unwrap_or(i64::MAX);
    let running: Vec<String> = crate::with_db!(db, pool => sqlx::query_scalar(
        "SELECT id FROM synthesis_jobs WHERE state = 'running' \
         AND (run_seen_ms IS NULL OR run_seen_ms < $1)",
    )
    .bind(cutoff)
    .fetch_all(pool)
    .await?);
    for id in running.iter().filter(|id| live.get(id).is_none()) {
        crate::with_db!(db, pool => sqlx::query(
            "UPDATE synthesis_jobs SET state = 'queued', progress_json = NULL \
             WHERE id = $1 AND state = 'running' AND (run_seen_ms IS NULL OR run_seen_ms < $2)",
        )
        .bind(id)
        .bind(cutoff)
        .execute(pool)
        .await
        .map(|_| ())?);
        tracing::info!(job = %id, "re-queued a job of a dead worker");
    }
    Ok(())
}

/// How long a run lease lasts without renewal: as long as apalis waits
/// before it re-queues a silent worker's tasks.
pub fn run_lease(config: &QueueConfig) -> Duration {
    Duration::from_secs(2 * config.heartbeat_interval_s.max(1))
}

/// Starts the worker; it runs until `shutdown` becomes true and every run
/// in flight has ended.
pub fn spawn_worker(
    db: Db,
    executor: Arc<Executor>,
    config: QueueConfig,
    workers: usize,
    shutdown: watch::Receiver<bool>,
) -> JoinHandle<()> {
    let name = worker_name(&db);
    if let Db::Postgres(_) = db {
        tokio::spawn(sweep_orphans(
            db.clone(),
            executor.clone(),
            config.clone(),
            shutdown.clone(),
        ));
    }
    tokio::spawn(async move {
        tracing::info!(worker = %name, backend = db.backend(), workers, "job worker starting");
        let mut first = true;
        loop {
            if *shutdown.borrow() {
                return;
            }
            let backoff = ExponentialBackoffMaker::new(
                Duration::from_millis(config.retry_backoff_min_ms),
                Duration::from_millis(config.retry_backoff_max_ms.max(config.retry_backoff_min_ms)),
                0.25,
                HasherRng::default(),
            );
            let Ok(mut backoff) = backoff else {
                tracing::error!("queue.retry_backoff_* do not make a valid backoff");
                return;
            };
            let policy = RetryPolicy::retries(config.retries)
                .with_backoff(backoff.make_backoff())
                .retry_if(is_retryable);
            let mut stop = shutdown.clone();
            let signal = async move {
                let _ = stop.wait_for(|s| *s).await;
                Ok::<(), std::io::Error>(())
            };
            let heartbeat = Duration::from_secs(config.heartbeat_interval_s);
            let poll = Duration::from_millis(config.poll_interval_ms);
            let result = match &db {
                Db::Sqlite(pool) => {
                    let storage_config = apalis_sqlite::Config::default()
                        .queue(QUEUE)
                        .batch_size(1)
                        .heartbeat_interval(heartbeat)
                        .missed_heartbeats(2);
                    let backend = SqliteStorage::<SynthesisTask>::new(pool)
                        .with_config(storage_config)
                        .after_start({
                            let live = executor.live.clone();
                            let db = db.clone();
                            move |_| {
                                let live = live.clone();
                                let db = db.clone();
                                async move {
                                    requeue_orphans(&db, &live, None)
                                        .await
                                        .map_err(apalis_sqlite::Error::from)
                                }
                            }
                        })
                        .poll_with_interval(poll);
                    WorkerBuilder::new(name.as_str())
                        .backend(backend)
                        .concurrency(workers.max(1))
                        .retry(policy)
                        .data(executor.clone())
                        .build(run_task)
                        .run_until(signal)
                        .await
                }
                Db::Postgres(pool) => {
                    let storage_config = apalis_postgres::Config::default()
                        .queue(QUEUE)
                        .batch_size(1)
                        .heartbeat_interval(heartbeat)
                        .missed_heartbeats(2);
                    let backend = PostgresStorage::<SynthesisTask>::new(pool)
                        .with_config(storage_config)
                        .poll_with_interval(poll);
                    WorkerBuilder::new(name.as_str())
                        .backend(backend)
                        .concurrency(workers.max(1))
                        .retry(policy)
                        .data(executor.clone())
                        .build(run_task)
                        .run_until(signal)
                        .await
                }
            };
            match result {
                Ok(()) => return,
                Err(e) => {
                    // Most often: the previous process's lease has not
                    // expired yet (WORKER_ALREADY_EXISTS), or the database
                    // is restarting. Try again.
                    if first {
                        tracing::info!(error = %e, "job worker waiting for its lease or the database");
                    } else {
                        tracing::debug!(error = %e, "job worker not started yet");
                    }
                    first = false;
                    let mut stop = shutdown.clone();
                    tokio::select! {
                        _ = tokio::time::sleep(Duration::from_millis(500)) => {}
                        _ = stop.wait_for(|s| *s) => return,
                    }
                }
            }
        }
    })
}

/// PostgreSQL: every heartbeat, shows the jobs of dead workers as queued.
async fn sweep_orphans(
    db: Db,
    executor: Arc<Executor>,
    config: QueueConfig,
    mut shutdown: watch::Receiver<bool>,
) {
    let mut tick = tokio::time::interval(Duration::from_secs(config.heartbeat_interval_s.max(1)));
    let lease = run_lease(&config).as_millis() as i64;
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = shutdown.wait_for(|s| *s) => return,
        }
        let cutoff = db::now_ms() - lease;
        if let Err(e) = requeue_orphans(&db, &executor.live, Some(cutoff)).await {
            tracing::debug!(error = %e, "orphan sweep failed; trying again at the next heartbeat");
        }
    }
}
