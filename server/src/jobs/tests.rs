//! Queue unit tests: the executor, retries, cancellation, timeouts,
//! shutdown and duplicate delivery, driven through the real apalis queue
//! and the real SQLite database.
//!
//! These tests use [`TrackSummaryRunner`], a small real runner that walks the
//! capture's object track frame by frame and writes its summary as the
//! `json` output, instead of the diffusion model: they test the queue's
//! behaviour, which does not depend on what a run computes, and they need
//! to control how long a run takes. The API tests in `server/tests/` run
//! the real OMOMO model.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use bytes::Bytes;

use crate::api::{CreateJobRequest, JobResponse, JobState, OutputFormat};
use crate::auth::Tenant;
use crate::captures::upload::{CaptureUpload, UploadPart};
use crate::config::ServerConfig;
use crate::jobs::runner::{
    JobRunner, ModelInfo, ModelLookup, RunError, RunInput, RunOutput, RunProgress,
};
use crate::server::{AppState, Server};

/// Walks the track, one frame per step, `pace` per frame; writes
/// `{"frames": n, "path_length_m": x}` per sample.
struct TrackSummaryRunner {
    pace: Duration,
    runs: AtomicUsize,
}

impl TrackSummaryRunner {
    fn new(pace: Duration) -> Arc<Self> {
        Arc::new(Self {
            pace,
            runs: AtomicUsize::new(0),
        })
    }
}

impl JobRunner for TrackSummaryRunner {
    fn model(&self, name: &str) -> Result<ModelInfo, ModelLookup> {
        match name {
            "default" => Ok(ModelInfo {
                schedule_steps: 1000,
                default_sampler: crate::api::SamplerName::Ddim,
                default_ddim_steps: 50,
            }),
            _ => Err(ModelLookup::Unknown),
        }
    }

    fn readiness(&self) -> Vec<Result<String, String>> {
        vec![Ok("model: track summary".into())]
    }

    fn run(
        &self,
        input: RunInput<'_>,
        progress: &mut dyn FnMut(RunProgress),
        stop: &AtomicBool,
    ) -> Result<Vec<RunOutput>, RunError> {
        self.runs.fetch_add(1, Ordering::SeqCst);
        let poses: Vec<_> = input
            .track
            .segments
            .iter()
            .flat_map(|s| s.poses.iter())
            .collect();
        let steps = poses.len() as u32;
        let mut length = 0.0;
        for (i, pair) in poses.windows(2).enumerate() {
            if stop.load(Ordering::SeqCst) {
                return Err(RunError::Stopped);
            }
            length += (pair[1].translation - pair[0].translation).length();
            progress(RunProgress {
                stage: "walk",
                window: 0,
                windows: 1,
                step: i as u32 + 1,
                steps,
                fraction: (i + 1) as f64 / steps as f64,
            });
            std::thread::sleep(self.pace);
        }
        let json = serde_json::json!({"frames": steps, "path_length_m": length});
        Ok((0..input.spec.samples)
            .map(|sample| RunOutput {
                sample,
                format: OutputFormat::Json,
                bytes: json.to_string().into_bytes(),
            })
            .collect())
    }
}

/// A Stray Scanner odometry file: 3 s at 30 Hz, the phone sliding 1 m
/// along x at 1 m height.
fn odometry_csv() -> Vec<u8> {
    let mut csv = String::from("timestamp, frame, x, y, z, qx, qy, qz, qw\n");
    for i in 0..90 {
        let t = 1000.0 + i as f64 / 30.0;
        csv.push_str(&format!(
            "{t:.6},{i},{:.6},1.0,0.0,1.0,0.0,0.0,0.0\n",
            i as f64 / 90.0
        ));
    }
    csv.into_bytes()
}

const BOX_OBJ: &str = "v -0.2 0 -0.2\nv 0.2 0 -0.2\nv 0.2 0 0.2\nv -0.2 0 0.2\n\
v -0.2 0.4 -0.2\nv 0.2 0.4 -0.2\nv 0.2 0.4 0.2\nv -0.2 0.4 0.2\n\
f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";

struct Harness {
    server: Option<Server>,
    state: AppState,
    tenant: Tenant,
    capture_id: String,
    _dir: Option<tempfile::TempDir>,
}

async fn start(
    dir: &std::path::Path,
    runner: Arc<TrackSummaryRunner>,
    tweak: impl FnOnce(&mut ServerConfig),
) -> (Server, AppState) {
    let mut config = ServerConfig {
        data_dir: dir.to_path_buf(),
        ..ServerConfig::default()
    };
    config.queue.heartbeat_interval_s = 1;
    config.queue.poll_interval_ms = 20;
    config.queue.retry_backoff_min_ms = 100;
    config.queue.retry_backoff_max_ms = 100;
    tweak(&mut config);
    let server = Server::start(config, runner).await.unwrap();
    let state = server.state();
    (server, state)
}

impl Harness {
    async fn new(runner: Arc<TrackSummaryRunner>, tweak: impl FnOnce(&mut ServerConfig)) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let (server, state) = start(dir.path(), runner, tweak).await;
        let tenant = Tenant("acme".into());
        let upload = CaptureUpload {
            pose_log: UploadPart {
                file_name: "odometry.csv".into(),
                bytes: Bytes::from(odometry_csv()),
            },
            mesh: UploadPart {
                file_name: "box.obj".into(),
                bytes: Bytes::from_static(BOX_OBJ.as_bytes()),
            },
            offset: None,
            options: serde_json::json!({}),
        };
        let capture = state.captures.create(&tenant, upload).await.unwrap();
        Self {
            server: Some(server),
            state,
            tenant,
            capture_id: capture.id,
            _dir: Some(dir),
        }
    }

    async fn submit(&self, extra: serde_json::Value) -> JobResponse {
        let mut body = serde_json::json!({"capture_id": self.capture_id, "formats": ["json"]});
        if let (Some(b), Some(e)) = (body.as_object_mut(), extra.as_object()) {
            b.extend(e.clone());
        }
        let req: CreateJobRequest = serde_json::from_value(body).unwrap();
        self.state
            .jobs
            .submit(&self.tenant, req, None)
            .await
            .unwrap()
            .job
    }

    async fn wait(
        &self,
        id: &str,
        timeout: Duration,
        done: impl Fn(&JobResponse) -> bool,
    ) -> JobResponse {
        let start = Instant::now();
        loop {
            let job = self.state.jobs.get(&self.tenant, id).await.unwrap();
            if done(&job) {
                return job;
            }
            assert!(start.elapsed() < timeout, "timed out waiting: {job:?}");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    async fn stop(mut self) -> tempfile::TempDir {
        if let Some(server) = self.server.take() {
            server.shutdown().await;
        }
        self._dir.take().unwrap()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_runs_once_and_stores_every_sample() {
    let runner = TrackSummaryRunner::new(Duration::ZERO);
    let h = Harness::new(runner.clone(), |_| {}).await;
    let job = h.submit(serde_json::json!({"samples": 2})).await;
    assert_eq!(job.state, JobState::Queued);
    let done = h
        .wait(&job.id, Duration::from_secs(20), |j| j.state.is_terminal())
        .await;
    assert_eq!(done.state, JobState::Succeeded, "{done:?}");
    assert_eq!(done.attempts, 1);
    assert_eq!(done.outputs.len(), 2);
    assert_eq!(done.progress.percent, 100.0);
    let out = h
        .state
        .jobs
        .output(&h.tenant, &job.id, "json", 1)
        .await
        .unwrap();
    let bytes = h
        .state
        .store
        .get(&out.object_key.as_str().into())
        .await
        .unwrap();
    let summary: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    assert!(summary["frames"].as_u64().unwrap() >= 60, "{summary}");
    assert_eq!(out.sha256, crate::auth::sha256_hex(&bytes));
    assert_eq!(runner.runs.load(Ordering::SeqCst), 1);
    h.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn canceling_a_running_job_stops_it_promptly_and_a_queued_one_never_runs() {
    let runner = TrackSummaryRunner::new(Duration::from_millis(30));
    let h = Harness::new(runner.clone(), |c| c.workers = 1).await;
    let first = h.submit(serde_json::json!({})).await;
    h.wait(&first.id, Duration::from_secs(20), |j| {
        j.state == JobState::Running && j.progress.step > 2
    })
    .await;
    // With the only worker busy, the next job is first in the queue.
    let second = h.submit(serde_json::json!({})).await;
    assert_eq!(second.progress.queue_position, Some(1));
    let canceled = h.state.jobs.cancel(&h.tenant, &second.id).await.unwrap();
    assert!(canceled.done);
    assert_eq!(canceled.job.state, JobState::Canceled);
    let asked = Instant::now();
    let outcome = h.state.jobs.cancel(&h.tenant, &first.id).await.unwrap();
    assert!(!outcome.done, "a running job is only asked to stop");
    let stopped = h
        .wait(&first.id, Duration::from_secs(5), |j| j.state.is_terminal())
        .await;
    assert_eq!(stopped.state, JobState::Canceled);
    assert!(
        asked.elapsed() < Duration::from_secs(1),
        "took {:?}",
        asked.elapsed()
    );
    // Give the worker time to (wrongly) pick up the canceled second job.
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(runner.runs.load(Ordering::SeqCst), 1);
    let again = h.state.jobs.cancel(&h.tenant, &first.id).await.unwrap_err();
    assert_eq!(again.code(), "job_finished");
    h.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_over_the_time_limit_fails_and_is_not_retried() {
    let runner = TrackSummaryRunner::new(Duration::from_millis(50));
    let h = Harness::new(runner.clone(), |c| c.queue.job_timeout_s = 1).await;
    let job = h.submit(serde_json::json!({})).await;
    let done = h
        .wait(&job.id, Duration::from_secs(20), |j| j.state.is_terminal())
        .await;
    assert_eq!(done.state, JobState::Failed);
    assert_eq!(done.error.unwrap().code, "job_timeout");
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(runner.runs.load(Ordering::SeqCst), 1);
    h.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn transient_failures_are_retried_with_backoff_and_bad_input_is_not() {
    let runner = TrackSummaryRunner::new(Duration::ZERO);
    let h = Harness::new(runner.clone(), |c| c.queue.retries = 2).await;
    // Transient: the stored pose log disappears (storage failure).
    let pose =
        crate::store::BlobStore::capture_key(&h.capture_id, crate::store::CapturePart::PoseLog);
    let original = h.state.store.get(&pose).await.unwrap();
    std::fs::remove_file(
        h._dir
            .as_ref()
            .unwrap()
            .path()
            .join("objects")
            .join(pose.as_ref()),
    )
    .unwrap();
    let started = Instant::now();
    let job = h.submit(serde_json::json!({})).await;
    let failed = h
        .wait(&job.id, Duration::from_secs(20), |j| j.state.is_terminal())
        .await;
    assert_eq!(failed.state, JobState::Failed);
    assert_eq!(failed.error.as_ref().unwrap().code, "storage_unavailable");
    assert_eq!(failed.attempts, 3, "1 run + 2 retries: {failed:?}");
    assert!(
        started.elapsed() >= Duration::from_millis(200),
        "two backoffs of 100 ms"
    );
    // Permanent: the stored pose log is garbage; one attempt only.
    h.state
        .store
        .put(&pose, Bytes::from_static(b"not a pose log"))
        .await
        .unwrap();
    let job = h.submit(serde_json::json!({})).await;
    let failed = h
        .wait(&job.id, Duration::from_secs(20), |j| j.state.is_terminal())
        .await;
    assert_eq!(
        failed.error.as_ref().unwrap().code,
        "capture_unreadable",
        "{failed:?}"
    );
    assert_eq!(failed.attempts, 1);
    // Restored: the same capture works again.
    h.state.store.put(&pose, original).await.unwrap();
    let job = h.submit(serde_json::json!({})).await;
    let ok = h
        .wait(&job.id, Duration::from_secs(20), |j| j.state.is_terminal())
        .await;
    assert_eq!(ok.state, JobState::Succeeded);
    h.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_puts_a_running_job_back_and_the_next_start_finishes_it() {
    let slow = TrackSummaryRunner::new(Duration::from_millis(40));
    let h = Harness::new(slow.clone(), |_| {}).await;
    let job = h.submit(serde_json::json!({})).await;
    h.wait(&job.id, Duration::from_secs(20), |j| {
        j.state == JobState::Running && j.progress.step > 1
    })
    .await;
    let state = h.state.clone();
    let tenant = h.tenant.clone();
    let dir = h.stop().await;
    let row = crate::jobs::rows::load(&state.db, &job.id).await;
    assert!(row.is_err() || row.unwrap().unwrap().state == JobState::Queued);
    let fast = TrackSummaryRunner::new(Duration::ZERO);
    let (server, state) = start(dir.path(), fast.clone(), |_| {}).await;
    let start = Instant::now();
    let done = loop {
        let job = state.jobs.get(&tenant, &job.id).await.unwrap();
        if job.state.is_terminal() {
            break job;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "{job:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert_eq!(done.state, JobState::Succeeded, "{done:?}");
    assert_eq!(done.attempts, 2);
    assert_eq!(fast.runs.load(Ordering::SeqCst), 1);
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_redelivered_task_waits_for_the_run_in_flight_instead_of_running_twice() {
    let runner = TrackSummaryRunner::new(Duration::from_millis(10));
    let h = Harness::new(runner.clone(), |c| c.workers = 0).await;
    let job = h.submit(serde_json::json!({})).await;
    let executor = Arc::new(crate::jobs::executor::Executor {
        db: h.state.db.clone(),
        owner: "test-owner".into(),
        store: h.state.store.clone(),
        live: h.state.jobs.live().clone(),
        runner: runner.clone(),
        metrics: h.state.metrics.clone(),
        queue: h.state.config.queue.clone(),
        limits: h.state.config.limits.clone(),
    });
    let (a, b) = tokio::join!(executor.run(&job.id, 1), executor.run(&job.id, 1));
    assert!(a.is_ok() && b.is_ok());
    assert_eq!(runner.runs.load(Ordering::SeqCst), 1);
    let done = h.state.jobs.get(&h.tenant, &job.id).await.unwrap();
    assert_eq!((done.state, done.attempts), (JobState::Succeeded, 1));
    h.stop().await;
}
