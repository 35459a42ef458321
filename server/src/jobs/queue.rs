//! The durable queue: apalis 1.0 on its SQLite backend, in the server's
//! database file.
//!
//! A job is pushed in the same transaction that inserts its `synthesis_jobs` row, with
//! the job's ULID as apalis task id, so a job is queued if and only if it
//! exists. One apalis worker (named [`WORKER_NAME`]) runs up to `workers`
//! tasks at once and heartbeats every `queue.heartbeat_interval_s`.
//!
//! Leases: a task being run is locked by the worker's name. If the process
//! dies (kill -9), the worker stops heartbeating; when the server starts
//! again, apalis refuses to register the name until one heartbeat period has
//! passed since the last beat (so two live processes can never hold it),
//! then re-queues every task the dead incarnation held, and the job runs
//! again from the start. [`spawn_worker`] retries registration until then,
//! and once registered marks the dead incarnation's `running` jobs queued.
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
use apalis_sqlite::SqliteStorage;
use serde::{Deserialize, Serialize};
use sqlx::{Sqlite, SqlitePool, Transaction};
use tokio::sync::watch;
use tokio::task::JoinHandle;
use ulid::Ulid;

use crate::config::QueueConfig;
use crate::error::AppError;
use crate::jobs::executor::Executor;
use crate::jobs::live::LiveJobs;

/// apalis queue (its `job_type` column) of synthesis jobs.
pub const QUEUE: &str = "omomo.synthesis";

/// The apalis worker name; its heartbeat row is the process's lease.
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

/// Queues job `job_id` (whose ULID is `ulid`) inside `tx`.
pub async fn enqueue(
    tx: &mut Transaction<'_, Sqlite>,
    ulid: Ulid,
    job_id: &str,
) -> Result<(), AppError> {
    let payload = serde_json::to_vec(&SynthesisTask {
        job_id: job_id.to_owned(),
    })
    .map_err(AppError::internal)?;
    let task = TaskBuilder::new(payload)
        .task_id(TaskId::from_ulid(ulid))
        .max_attempts(APALIS_MAX_ATTEMPTS)
        .idempotency_key(job_id)
        .build();
    apalis_sqlite::queries::push_tasks(&mut **tx, QUEUE, &[task])
        .await
        .map_err(AppError::internal)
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

/// Marks `running` jobs that no run of this process holds as queued. Called
/// once the worker holds the lease, so such rows are left over from a
/// process that died; their tasks were re-queued by apalis at registration.
async fn requeue_orphans(pool: &SqlitePool, live: &LiveJobs) -> Result<(), apalis_sqlite::Error> {
    let running: Vec<String> =
        sqlx::query_scalar("SELECT id FROM synthesis_jobs WHERE state = 'running'")
            .fetch_all(pool)
            .await?;
    for id in running.iter().filter(|id| live.get(id).is_none()) {
        sqlx::query(
            "UPDATE synthesis_jobs SET state = 'queued', progress_json = NULL WHERE id = ? AND state = 'running'",
        )
        .bind(id)
        .execute(pool)
        .await?;
        tracing::info!(job = %id, "re-queued a job of a dead worker");
    }
    Ok(())
}

/// Starts the worker; it runs until `shutdown` becomes true and every run
/// in flight has ended.
pub fn spawn_worker(
    pool: SqlitePool,
    executor: Arc<Executor>,
    config: QueueConfig,
    workers: usize,
    shutdown: watch::Receiver<bool>,
) -> JoinHandle<()> {
    tokio::spawn(async move {
        let mut first = true;
        loop {
            if *shutdown.borrow() {
                return;
            }
            let storage_config = apalis_sqlite::Config::default()
                .queue(QUEUE)
                .batch_size(1)
                .heartbeat_interval(Duration::from_secs(config.heartbeat_interval_s))
                .missed_heartbeats(2);
            let backend = SqliteStorage::<SynthesisTask>::new(&pool)
                .with_config(storage_config)
                .after_start({
                    let live = executor.live.clone();
                    move |storage| {
                        let pool = storage.pool().clone();
                        let live = live.clone();
                        async move { requeue_orphans(&pool, &live).await }
                    }
                })
                .poll_with_interval(Duration::from_millis(config.poll_interval_ms));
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
            let worker = WorkerBuilder::new(WORKER_NAME)
                .backend(backend)
                .concurrency(workers.max(1))
                .retry(policy)
                .data(executor.clone())
                .build(run_task);
            let mut stop = shutdown.clone();
            let signal = async move {
                let _ = stop.wait_for(|s| *s).await;
                Ok::<(), std::io::Error>(())
            };
            match worker.run_until(signal).await {
                Ok(()) => return,
                Err(e) => {
                    // Most often: the previous process's lease has not
                    // expired yet (WORKER_ALREADY_EXISTS). Try again.
                    if first {
                        tracing::info!(error = %e, "job worker waiting for its lease");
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
