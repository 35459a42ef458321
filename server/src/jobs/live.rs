//! In-memory state of the jobs this process is running: stop flags, the
//! freshest progress, and a broadcast of job events for SSE clients.
//!
//! The database stays the source of truth (progress is written there about
//! once a second); this registry makes cancellation reach the model within
//! one denoising step and lets `GET /v1/jobs/{id}` and `/events` show
//! progress as it happens. It also guarantees that one process never runs
//! the same job twice at once, whatever the queue delivers.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::{Arc, Mutex};

use tokio::sync::broadcast;

use crate::api::{JobProgress, JobState};

/// Why a run is being stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum StopReason {
    /// Not stopping.
    None = 0,
    /// The client canceled the job.
    Canceled = 1,
    /// The per-job time limit passed.
    Timeout = 2,
    /// The server is shutting down; the job goes back to the queue.
    Shutdown = 3,
}

/// One running job.
#[derive(Debug)]
pub struct LiveJob {
    /// Read by the model between denoising steps.
    pub stop: AtomicBool,
    reason: AtomicU8,
    progress: Mutex<JobProgress>,
}

impl LiveJob {
    /// Asks the run to stop; the first reason given wins.
    pub fn request_stop(&self, reason: StopReason) {
        let _ = self.reason.compare_exchange(
            StopReason::None as u8,
            reason as u8,
            Ordering::SeqCst,
            Ordering::SeqCst,
        );
        self.stop.store(true, Ordering::SeqCst);
    }

    /// Why the run was asked to stop.
    pub fn stop_reason(&self) -> StopReason {
        match self.reason.load(Ordering::SeqCst) {
            1 => StopReason::Canceled,
            2 => StopReason::Timeout,
            3 => StopReason::Shutdown,
            _ => StopReason::None,
        }
    }

    /// The latest progress.
    pub fn progress(&self) -> JobProgress {
        match self.progress.lock() {
            Ok(p) => p.clone(),
            Err(poisoned) => poisoned.into_inner().clone(),
        }
    }

    fn set_progress(&self, progress: JobProgress) {
        match self.progress.lock() {
            Ok(mut p) => *p = progress,
            Err(poisoned) => *poisoned.into_inner() = progress,
        }
    }
}

/// Something that happened to a job.
#[derive(Debug, Clone, PartialEq)]
pub enum JobEvent {
    /// New progress of a running job.
    Progress {
        /// Job id.
        job_id: Arc<str>,
        /// The progress.
        progress: JobProgress,
    },
    /// The job changed state (the database already has the new state).
    State {
        /// Job id.
        job_id: Arc<str>,
        /// The new state.
        state: JobState,
    },
}

impl JobEvent {
    /// The job the event is about.
    pub fn job_id(&self) -> &str {
        match self {
            Self::Progress { job_id, .. } | Self::State { job_id, .. } => job_id,
        }
    }
}

/// The registry of this process's running jobs.
#[derive(Debug)]
pub struct LiveJobs {
    running: Mutex<HashMap<String, Arc<LiveJob>>>,
    events: broadcast::Sender<JobEvent>,
}

impl Default for LiveJobs {
    fn default() -> Self {
        Self {
            running: Mutex::new(HashMap::new()),
            events: broadcast::channel(1024).0,
        }
    }
}

/// Removes a job from the registry when its run ends, however it ends.
#[derive(Debug)]
pub struct LiveGuard<'a> {
    registry: &'a LiveJobs,
    job_id: String,
    /// The registered job.
    pub job: Arc<LiveJob>,
}

impl Drop for LiveGuard<'_> {
    fn drop(&mut self) {
        if let Ok(mut running) = self.registry.running.lock() {
            running.remove(&self.job_id);
        }
    }
}

impl LiveJobs {
    /// Registers `job_id` as running here; `None` if it already is (a
    /// duplicate delivery from the queue, which must then not run).
    pub fn start(&self, job_id: &str, progress: JobProgress) -> Option<LiveGuard<'_>> {
        let mut running = self.running.lock().ok()?;
        if running.contains_key(job_id) {
            return None;
        }
        let job = Arc::new(LiveJob {
            stop: AtomicBool::new(false),
            reason: AtomicU8::new(StopReason::None as u8),
            progress: Mutex::new(progress),
        });
        running.insert(job_id.to_owned(), job.clone());
        Some(LiveGuard {
            registry: self,
            job_id: job_id.to_owned(),
            job,
        })
    }

    /// The running job `job_id`, if this process runs it.
    pub fn get(&self, job_id: &str) -> Option<Arc<LiveJob>> {
        self.running.lock().ok()?.get(job_id).cloned()
    }

    /// Asks every running job to stop for `reason`; returns how many.
    pub fn stop_all(&self, reason: StopReason) -> usize {
        let Ok(running) = self.running.lock() else {
            return 0;
        };
        for job in running.values() {
            job.request_stop(reason);
        }
        running.len()
    }

    /// How many jobs run here now.
    pub fn running_count(&self) -> usize {
        self.running.lock().map(|r| r.len()).unwrap_or(0)
    }

    /// Records new progress of a running job and tells subscribers.
    pub fn report(&self, job_id: &str, job: &LiveJob, progress: JobProgress) {
        job.set_progress(progress.clone());
        let _ = self.events.send(JobEvent::Progress {
            job_id: Arc::from(job_id),
            progress,
        });
    }

    /// Tells subscribers that a job changed state.
    pub fn announce(&self, job_id: &str, state: JobState) {
        let _ = self.events.send(JobEvent::State {
            job_id: Arc::from(job_id),
            state,
        });
    }

    /// A receiver of every job event from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<JobEvent> {
        self.events.subscribe()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn progress(step: u32) -> JobProgress {
        JobProgress {
            stage: "hands".into(),
            window: 0,
            windows: 1,
            step,
            steps: 10,
            percent: 0.0,
            queue_position: None,
        }
    }

    #[test]
    fn a_job_runs_at_most_once_per_process_and_unregisters_on_drop() {
        let live = LiveJobs::default();
        let guard = live.start("job_a", progress(0)).unwrap();
        assert!(live.start("job_a", progress(0)).is_none());
        assert_eq!(live.running_count(), 1);
        drop(guard);
        assert!(live.get("job_a").is_none());
        assert!(live.start("job_a", progress(0)).is_some());
    }

    #[test]
    fn the_first_stop_reason_wins_and_sets_the_flag() {
        let live = LiveJobs::default();
        let guard = live.start("job_b", progress(0)).unwrap();
        guard.job.request_stop(StopReason::Canceled);
        live.stop_all(StopReason::Shutdown);
        assert!(guard.job.stop.load(Ordering::SeqCst));
        assert_eq!(guard.job.stop_reason(), StopReason::Canceled);
    }

    #[tokio::test]
    async fn subscribers_see_progress_and_state_events() {
        let live = LiveJobs::default();
        let mut rx = live.subscribe();
        let guard = live.start("job_c", progress(0)).unwrap();
        live.report("job_c", &guard.job, progress(3));
        live.announce("job_c", JobState::Succeeded);
        assert_eq!(guard.job.progress().step, 3);
        assert!(
            matches!(rx.recv().await.unwrap(), JobEvent::Progress { progress, .. } if progress.step == 3)
        );
        assert!(matches!(
            rx.recv().await.unwrap(),
            JobEvent::State {
                state: JobState::Succeeded,
                ..
            }
        ));
    }
}
