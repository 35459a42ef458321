//! Durability of the real `omomo` binary: SIGKILL in the middle of a job,
//! restart, and the job runs again to completion with uploads and outputs
//! intact; and two processes on one data directory never run one job at
//! the same time. Runs the real model (skipped when the shipped model is
//! missing, unless `OMOMO_SHARED_DATA` is set).

mod common;

use std::time::{Duration, Instant};

use common::{Binary, Client, box_obj, odometry_csv, require_model};
use serde_json::{Value, json};

async fn upload_and_submit(client: &Client, job: Value) -> (String, String) {
    let (status, capture) = client
        .upload(
            "odometry.csv",
            odometry_csv(4),
            "box.obj",
            box_obj(0.4, 0.3, 0.2).into_bytes(),
            None,
        )
        .await;
    assert_eq!(status, 201, "{capture}");
    let capture = capture["id"].as_str().unwrap().to_owned();
    let mut body = job;
    body["capture_id"] = json!(capture);
    let (status, job) = client.post_json("/v1/jobs", &body).await;
    assert_eq!(status, 202, "{job}");
    (capture, job["id"].as_str().unwrap().to_owned())
}

#[test]
fn kill_9_mid_job_then_restart_runs_the_job_to_completion() {
    if !require_model() {
        return;
    }
    let data = tempfile::tempdir().unwrap();
    let token = Binary::token(data.path(), "ci", "acme");
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let first = Binary::serve(data.path(), &[]);
    let client = Client::new(&first.base, Some(token.clone()));
    // DDPM over the full schedule: long enough to be killed mid-run.
    let (capture, job) = runtime.block_on(upload_and_submit(
        &client,
        json!({"sampler": "ddpm", "formats": ["json", "glb"], "seed": 11}),
    ));
    let running = runtime.block_on(client.wait_job(&job, Duration::from_secs(120), |j| {
        j["state"] == "running" && j["progress"]["step"].as_u64().unwrap_or(0) > 0
    }));
    assert_eq!(running["attempts"], 1);
    first.kill9();

    let second = Binary::serve(data.path(), &[]);
    let client = Client::new(&second.base, Some(token));
    let started = Instant::now();
    let done = runtime.block_on(client.wait_job(&job, Duration::from_secs(1800), |j| {
        j["state"] != "queued" && j["state"] != "running"
    }));
    eprintln!("re-run finished in {:?}", started.elapsed());
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(
        done["attempts"], 2,
        "one killed run, one complete run: {done}"
    );
    assert_eq!(done["parameters"]["seed"], 11);
    runtime.block_on(async {
        let (status, _) = client.get_json(&format!("/v1/captures/{capture}")).await;
        assert_eq!(status, 200, "the upload survived the kill");
        for format in ["json", "glb"] {
            let r = client
                .request(
                    reqwest::Method::GET,
                    &format!("/v1/jobs/{job}/outputs/{format}"),
                )
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 200, "{format}");
            assert!(!r.bytes().await.unwrap().is_empty());
        }
        let (_, list) = client.get_json("/v1/jobs").await;
        assert_eq!(
            list["items"].as_array().unwrap().len(),
            1,
            "the job exists once"
        );
    });
}

#[test]
fn a_second_process_on_the_same_data_dir_does_not_run_a_running_job() {
    if !require_model() {
        return;
    }
    let data = tempfile::tempdir().unwrap();
    let token = Binary::token(data.path(), "ci", "acme");
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let first = Binary::serve(data.path(), &[]);
    let client = Client::new(&first.base, Some(token.clone()));
    let (_, job) = runtime.block_on(upload_and_submit(
        &client,
        json!({"sampler": "ddim", "steps": 1000, "formats": ["json"]}),
    ));
    runtime.block_on(client.wait_job(&job, Duration::from_secs(120), |j| j["state"] == "running"));
    // The second process serves the API but cannot take the worker lease
    // while the first heartbeats.
    let second = Binary::serve(data.path(), &[]);
    let other = Client::new(&second.base, Some(token));
    runtime.block_on(async {
        tokio::time::sleep(Duration::from_secs(4)).await;
        let (_, seen) = other.get_json(&format!("/v1/jobs/{job}")).await;
        assert_eq!(seen["state"], "running", "{seen}");
        assert_eq!(seen["attempts"], 1, "{seen}");
    });
    let done = runtime.block_on(client.wait_job(&job, Duration::from_secs(1800), |j| {
        j["state"] != "running" && j["state"] != "queued"
    }));
    assert_eq!(
        (done["state"].as_str(), done["attempts"].as_u64()),
        (Some("succeeded"), Some(1)),
        "{done}"
    );
    let metrics = runtime.block_on(async {
        other
            .request(reqwest::Method::GET, "/metrics")
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap()
    });
    assert!(metrics.contains("omomo_job_starts_total 0"), "{metrics}");
    drop(second);
    drop(first);
}
