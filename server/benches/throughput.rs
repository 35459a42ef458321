//! Throughput benchmark (report only): jobs per minute with one and with
//! two worker processes on a shared PostgreSQL queue.
//!
//! `cargo bench -p server --bench throughput [-- JOBS SECONDS]`
//! (JOBS jobs, default 12, each on a generated capture of SECONDS seconds,
//! default 20, at the shipped model's default steps.)
//!
//! It starts its own PostgreSQL server (as the scale-out test does), one
//! API process (`omomo serve --workers 0`) and 1 or 2 `omomo worker`
//! processes with one job task each, sharing a `file://` store, submits
//! JOBS jobs at once and times the first submit to the last success. Each
//! worker count runs twice: with the model's default thread pool (all
//! cores per process) and with `RAYON_NUM_THREADS=1` (one core per
//! process), which is the scaling a multi-core node sees.

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use common::services::Postgres;
use common::{Binary, Client, box_obj, node_args, odometry_csv};
use serde_json::{Value, json};

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let jobs: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(12);
    let seconds: u32 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(20);
    if !common::model_present() {
        eprintln!("no model bundle at {}", common::model_dir().display());
        std::process::exit(1);
    }
    let Some(pg) = Postgres::start() else {
        eprintln!("no PostgreSQL server binaries");
        std::process::exit(1);
    };
    let queue = pg.url();
    let shared = tempfile::tempdir().unwrap();
    let storage = format!("file://{}", shared.path().display());
    let dirs: Vec<tempfile::TempDir> = (0..3).map(|_| tempfile::tempdir().unwrap()).collect();
    let token = Binary::token_on_queue(&queue, "bench", "bench");
    let api_env = [("OMOMO_LIMITS__MAX_QUEUED_JOBS_PER_TENANT", "1000")];
    let api = Binary::start(
        "serve",
        &node_args(0, &queue, &storage, dirs[0].path()),
        &api_env,
    );
    let client = Client::new(&api.base, Some(token));
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (status, capture) = runtime.block_on(client.upload(
        "odometry.csv",
        odometry_csv(seconds),
        "box.obj",
        box_obj(0.4, 0.3, 0.3).into_bytes(),
        None,
    ));
    assert_eq!(status, 201, "{capture}");
    let capture = capture["id"].as_str().unwrap().to_owned();

    println!("| worker processes | threads per process | jobs | wall s | jobs/min | speed-up |");
    println!("|---|---|---|---|---|---|");
    for threads in [None, Some("1")] {
        let mut one = None;
        for processes in [1usize, 2] {
            let env: Vec<(&str, &str)> = threads
                .map(|t| ("RAYON_NUM_THREADS", t))
                .into_iter()
                .collect();
            let workers: Vec<Binary> = (0..processes)
                .map(|i| {
                    Binary::start(
                        "worker",
                        &node_args(1, &queue, &storage, dirs[1 + i].path()),
                        &env,
                    )
                })
                .collect();
            let wall = runtime.block_on(run_batch(&client, &capture, jobs));
            for w in workers {
                w.terminate();
            }
            let per_min = jobs as f64 / wall.as_secs_f64() * 60.0;
            let base = *one.get_or_insert(per_min);
            println!(
                "| {processes} | {} | {jobs} | {:.1} | {per_min:.1} | {:.2}× |",
                threads.unwrap_or("all cores"),
                wall.as_secs_f64(),
                per_min / base
            );
        }
    }
    drop(api);
    drop(pg);
}

async fn run_batch(client: &Client, capture: &str, jobs: usize) -> Duration {
    let t0 = Instant::now();
    let mut ids = Vec::new();
    for i in 0..jobs {
        let (status, job) = client
            .post_json(
                "/v1/jobs",
                &json!({"capture_id": capture, "formats": ["json"], "seed": i}),
            )
            .await;
        assert_eq!(status, 202, "{job}");
        ids.push(job["id"].as_str().unwrap().to_owned());
    }
    for id in &ids {
        let job: Value = client
            .wait_job(id, Duration::from_secs(3600), |j| {
                !matches!(j["state"].as_str(), Some("queued" | "running"))
            })
            .await;
        assert_eq!(job["state"], "succeeded", "{job}");
    }
    t0.elapsed()
}
