//! The server-sent event stream of one job (`GET /v1/jobs/{id}/events`).
//!
//! Events: `job` — the whole [`crate::api::JobResponse`], sent first and
//! after every state change; `progress` — a [`crate::api::JobProgress`]
//! while the job runs. The stream ends after the `job` event of a final
//! state. A client that lags behind the broadcast (or misses an event for
//! any reason) gets a fresh `job` snapshot instead: at worst it skips
//! progress, never a state.

use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use axum::response::sse::Event;
use futures::channel::mpsc;
use futures::{SinkExt, Stream};
use tokio::sync::broadcast::error::RecvError;

use crate::api::{JobResponse, JobState};
use crate::auth::Tenant;
use crate::error::AppError;
use crate::jobs::live::JobEvent;
use crate::jobs::service::JobService;

/// How often the stream re-reads the job even without events: the progress
/// of a job that runs in another process (a worker node) arrives this way,
/// from the row its run updates every second.
const RESYNC_EVERY: Duration = Duration::from_secs(1);

/// The event stream of job `id`; 404 if the tenant has no such job.
pub async fn stream(
    jobs: Arc<JobService>,
    tenant: Tenant,
    id: String,
) -> Result<impl Stream<Item = Result<Event, Infallible>>, AppError> {
    // Subscribe before the first read so no event falls in between.
    let mut events = jobs.live().subscribe();
    let first = jobs.snapshot(&tenant, &id).await?;
    let (mut tx, rx) = mpsc::channel::<Result<Event, Infallible>>(16);
    tokio::spawn(async move {
        let mut state = first.state;
        if tx.send(Ok(job_event(&first))).await.is_err() || state.is_terminal() {
            return;
        }
        loop {
            let resync = tokio::select! {
                event = events.recv() => match event {
                    Ok(JobEvent::Progress { job_id, progress }) if *job_id == *id => {
                        let event = Event::default()
                            .event("progress")
                            .json_data(&progress)
                            .unwrap_or_default();
                        if tx.send(Ok(event)).await.is_err() {
                            return;
                        }
                        false
                    }
                    Ok(JobEvent::State { job_id, .. }) => *job_id == *id,
                    Ok(JobEvent::Progress { .. }) => false,
                    Err(RecvError::Lagged(_)) => true,
                    Err(RecvError::Closed) => return,
                },
                _ = tokio::time::sleep(RESYNC_EVERY) => true,
            };
            if !resync {
                continue;
            }
            let Ok(job) = jobs.snapshot(&tenant, &id).await else {
                return;
            };
            if job.state != state || job.state == JobState::Running {
                state = job.state;
                if tx.send(Ok(job_event(&job))).await.is_err() {
                    return;
                }
            }
            if state.is_terminal() {
                return;
            }
        }
    });
    Ok(rx)
}

fn job_event(job: &JobResponse) -> Event {
    Event::default()
        .event("job")
        .json_data(job)
        .unwrap_or_default()
}
