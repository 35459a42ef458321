//! Scale-out on real engines: one API process (`omomo serve --workers 0`)
//! and worker processes (`omomo worker`) of the real binary, sharing a real
//! PostgreSQL queue and a real S3-compatible store (moto), each with its own
//! empty data directory. Through a worker killed with SIGKILL mid-job, an
//! API restart and a database restart, every job finishes exactly once and
//! every output written by a worker downloads intact from the API node.
//! These are the processes the Docker compose file runs.

mod common;

use std::collections::HashSet;
use std::time::{Duration, Instant};

use common::services::{Postgres, S3};
use common::{Binary, Client, box_obj, node_args, odometry_csv, require_model};
use serde_json::{Value, json};
use sha2::{Digest, Sha256};

/// `GET /v1/jobs/{id}` until it is final, riding out restarts (connection
/// errors and 503s while the API or the database is down).
async fn wait_final(client: &Client, id: &str, timeout: Duration) -> Value {
    let start = Instant::now();
    loop {
        if let Ok(r) = client
            .request(reqwest::Method::GET, &format!("/v1/jobs/{id}"))
            .send()
            .await
            && r.status() == 200
        {
            let job: Value = r.json().await.unwrap();
            if !matches!(job["state"].as_str(), Some("queued" | "running")) {
                return job;
            }
        }
        assert!(
            start.elapsed() < timeout,
            "job {id} not finished after {timeout:?}"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// Submits a job, retrying while the API or database restarts; with an
/// Idempotency-Key, so that a retried submit never makes a second job.
async fn submit(client: &Client, body: &Value, key: &str) -> String {
    let start = Instant::now();
    loop {
        let sent = client
            .request(reqwest::Method::POST, "/v1/jobs")
            .header("Idempotency-Key", key)
            .json(body)
            .send()
            .await;
        if let Ok(r) = sent {
            let status = r.status().as_u16();
            let job: Value = r.json().await.unwrap_or(Value::Null);
            if status == 202 || status == 200 {
                return job["id"].as_str().unwrap().to_owned();
            }
            assert!(status == 503, "submit answered {status}: {job}");
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "submit kept failing"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

fn started_jobs(metrics: &str) -> f64 {
    metrics
        .lines()
        .filter(|l| l.starts_with("omomo_job_starts_total"))
        .filter_map(|l| l.split_whitespace().last()?.parse::<f64>().ok())
        .sum()
}

#[test]
fn api_and_worker_processes_on_postgres_and_s3_run_every_job_exactly_once_through_faults() {
    if !require_model() {
        return;
    }
    let Some(mut pg) = Postgres::start() else {
        return;
    };
    let Some(s3) = S3::start("omomo") else {
        return;
    };
    let queue = pg.url();
    let storage = format!("s3://{}/objects", s3.bucket);
    let s3_env = s3.env();
    let mut env: Vec<(&str, &str)> = s3_env.iter().map(|(k, v)| (*k, v.as_str())).collect();
    env.push(("OMOMO_LIMITS__MAX_QUEUED_JOBS_PER_TENANT", "100"));
    let dirs: Vec<tempfile::TempDir> = (0..5).map(|_| tempfile::tempdir().unwrap()).collect();

    let token = Binary::token_on_queue(&queue, "ci", "acme");

    let api = Binary::start(
        "serve",
        &node_args(0, &queue, &storage, dirs[0].path()),
        &env,
    );
    let worker_a = Binary::start(
        "worker",
        &node_args(1, &queue, &storage, dirs[1].path()),
        &env,
    );
    let worker_b = Binary::start(
        "worker",
        &node_args(1, &queue, &storage, dirs[2].path()),
        &env,
    );
    let mut client = Client::new(&api.base, Some(token.clone()));
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let db = runtime.block_on(sqlx::PgPool::connect(&queue)).unwrap();

    let (status, capture) = runtime.block_on(client.upload(
        "odometry.csv",
        odometry_csv(4),
        "box.obj",
        box_obj(0.4, 0.3, 0.3).into_bytes(),
        None,
    ));
    assert_eq!(status, 201, "{capture}");
    let capture = capture["id"].as_str().unwrap().to_owned();

    // 1. SIGKILL the worker that runs a long job: the other one finishes it.
    let victim = runtime.block_on(submit(
        &client,
        &json!({"capture_id": capture, "sampler": "ddim", "steps": 1000,
                "formats": ["json", "glb"], "seed": 7}),
        "victim",
    ));
    runtime.block_on(client.wait_job(&victim, Duration::from_secs(120), |j| {
        j["state"] == "running" && j["progress"]["step"].as_u64().unwrap_or(0) > 0
    }));
    let owner: String = runtime
        .block_on(
            sqlx::query_scalar("SELECT run_owner FROM synthesis_jobs WHERE id = $1")
                .bind(&victim)
                .fetch_one(&db),
        )
        .unwrap();
    let pid: u32 = owner.split('-').nth(1).unwrap().parse().unwrap();
    let (killed, survivor) = if pid == worker_a.pid() {
        (worker_a, worker_b)
    } else {
        assert_eq!(pid, worker_b.pid(), "the job runs in one of our workers");
        (worker_b, worker_a)
    };
    killed.kill9();
    let killed_at = Instant::now();
    let done = runtime.block_on(wait_final(&client, &victim, Duration::from_secs(600)));
    eprintln!(
        "killed job finished {:?} after the kill",
        killed_at.elapsed()
    );
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(
        done["attempts"], 2,
        "one killed run, one complete run: {done}"
    );
    // A replacement worker joins.
    let worker_c = Binary::start(
        "worker",
        &node_args(1, &queue, &storage, dirs[3].path()),
        &env,
    );

    // 2. Thirty short jobs; the API process restarts after the first half
    //    and the database restarts while the rest run.
    let mut ids = Vec::new();
    for i in 0..15 {
        let body = json!({"capture_id": capture, "steps": 4, "formats": ["json"], "seed": i});
        ids.push(runtime.block_on(submit(&client, &body, &format!("job-{i}"))));
    }
    api.terminate();
    let api = Binary::start(
        "serve",
        &node_args(0, &queue, &storage, dirs[4].path()),
        &env,
    );
    client = Client::new(&api.base, Some(token.clone()));
    for i in 15..30 {
        let body = json!({"capture_id": capture, "steps": 4, "formats": ["json"], "seed": i});
        ids.push(runtime.block_on(submit(&client, &body, &format!("job-{i}"))));
    }
    let unfinished: i64 = runtime
        .block_on(
            sqlx::query_scalar(
                "SELECT COUNT(*) FROM synthesis_jobs WHERE state IN ('queued', 'running')",
            )
            .fetch_one(&db),
        )
        .unwrap();
    eprintln!("restarting the database with {unfinished} jobs unfinished");
    assert!(unfinished > 0, "the restart must hit jobs in flight");
    runtime.block_on(db.close());
    pg.restart();
    let db = runtime.block_on(sqlx::PgPool::connect(&queue)).unwrap();
    for id in &ids {
        let job = runtime.block_on(wait_final(&client, id, Duration::from_secs(600)));
        assert_eq!(job["state"], "succeeded", "{job}");
        assert_eq!(job["attempts"], 1, "run exactly once: {job}");
    }
    let unique: HashSet<&String> = ids.iter().collect();
    assert_eq!(unique.len(), 30, "thirty distinct jobs");
    let total: i64 = runtime
        .block_on(sqlx::query_scalar("SELECT COUNT(*) FROM synthesis_jobs").fetch_one(&db))
        .unwrap();
    assert_eq!(total, 31, "no job lost or duplicated by retried submits");

    // 3. Every output, written by some worker to S3, downloads intact from
    //    the (restarted) API node.
    runtime.block_on(async {
        for id in ids.iter().chain([&victim]) {
            let (_, job) = client.get_json(&format!("/v1/jobs/{id}")).await;
            for output in job["outputs"].as_array().unwrap() {
                let r = client
                    .request(reqwest::Method::GET, output["href"].as_str().unwrap())
                    .send()
                    .await
                    .unwrap();
                assert_eq!(r.status(), 200, "{output}");
                let etag = r.headers()["etag"].to_str().unwrap().to_owned();
                let bytes = r.bytes().await.unwrap();
                let digest: String = Sha256::digest(&bytes)
                    .iter()
                    .map(|b| format!("{b:02x}"))
                    .collect();
                assert_eq!(etag, format!("\"{digest}\""), "{id}: intact");
                assert_eq!(bytes.len() as u64, output["bytes"].as_u64().unwrap());
            }
        }
    });
    // Nothing was stored in any node's own data directory.
    for dir in &dirs {
        assert!(!dir.path().join("objects/jobs").exists());
    }

    // 4. A cancel sent to the API node stops the run on a worker node.
    let long = runtime.block_on(submit(
        &client,
        &json!({"capture_id": capture, "sampler": "ddim", "steps": 1000, "formats": ["json"]}),
        "to-cancel",
    ));
    runtime.block_on(client.wait_job(&long, Duration::from_secs(120), |j| {
        j["state"] == "running" && j["progress"]["step"].as_u64().unwrap_or(0) > 0
    }));
    let asked = Instant::now();
    let (status, body) =
        runtime.block_on(client.post_json(&format!("/v1/jobs/{long}/cancel"), &json!({})));
    assert!(status == 202 || status == 200, "{status}: {body}");
    let canceled = runtime.block_on(wait_final(&client, &long, Duration::from_secs(30)));
    let took = asked.elapsed();
    eprintln!("cross-process cancel took {took:?}");
    assert_eq!(canceled["state"], "canceled", "{canceled}");
    assert!(took < Duration::from_secs(3), "cancel took {took:?}");

    // Both live workers ran jobs.
    runtime.block_on(async {
        for worker in [&survivor, &worker_c] {
            let metrics = reqwest::get(format!("{}/metrics", worker.base))
                .await
                .unwrap()
                .text()
                .await
                .unwrap();
            assert!(started_jobs(&metrics) >= 1.0, "{}: {metrics}", worker.base);
        }
    });
}
