//! Load benchmark (report only): `GET /v1/jobs/{id}` while a job runs, and
//! the job's wall time on an idle server versus under that load.
//!
//! `cargo bench -p server --bench job_status [-- CONNECTIONS STEPS [RATE [split]]]`
//! (RATE: total requests per second; 0 or absent: as fast as possible)
//!
//! `split`: the deployment with a core reserved for the model. The API
//! server (in this process, `--workers 0`) and the load clients are pinned
//! to CPU 0; the job runs in an `omomo worker` process on the same data
//! directory pinned to CPU 1 with one model thread (`RAYON_NUM_THREADS=1`).
//! Without it, the server runs the job itself on all cores, sharing them
//! with the load.
//!
//! It starts the server in-process on 127.0.0.1 with the real OMOMO runner
//! and the shipped model, uploads a generated 4 s capture, then:
//! 1. runs a DDIM job with STEPS steps on the idle server (wall time);
//! 2. runs the same job again while CONNECTIONS keep-alive clients poll
//!    its status as fast as they can until it succeeds, and prints requests
//!    per second, p50/p90/p99/max latency and the job's wall time.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use server::{Server, ServerConfig};

fn odometry_csv(seconds: u32) -> Vec<u8> {
    let mut csv = String::from("timestamp, frame, x, y, z, qx, qy, qz, qw\n");
    for i in 0..seconds * 30 {
        let t = 1000.0 + f64::from(i) / 30.0;
        let x = (f64::from(i) / 60.0).sin() * 0.5;
        csv.push_str(&format!("{t:.6},{i},{x:.6},1.0,0.0,1.0,0.0,0.0,0.0\n"));
    }
    csv.into_bytes()
}

const BOX_OBJ: &str = "v -0.2 0 -0.2\nv 0.2 0 -0.2\nv 0.2 0 0.2\nv -0.2 0 0.2\n\
v -0.2 0.4 -0.2\nv 0.2 0.4 -0.2\nv 0.2 0.4 0.2\nv -0.2 0.4 0.2\n\
f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    if sorted.is_empty() {
        return Duration::ZERO;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

async fn run_job(
    http: &reqwest::Client,
    base: &str,
    token: &str,
    capture: &str,
    steps: u32,
) -> (String, Duration) {
    let t0 = Instant::now();
    let job: Value = http
        .post(format!("{base}/v1/jobs"))
        .bearer_auth(token)
        .json(
            &json!({"capture_id": capture, "sampler": "ddim", "steps": steps, "formats": ["json"]}),
        )
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let id = job["id"].as_str().unwrap().to_owned();
    loop {
        let job: Value = http
            .get(format!("{base}/v1/jobs/{id}"))
            .bearer_auth(token)
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        match job["state"].as_str() {
            Some("succeeded") => return (id, t0.elapsed()),
            Some("failed") | Some("canceled") => panic!("job ended {job}"),
            _ => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
}

/// A child process killed when dropped.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let connections: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(8);
    let steps: u32 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(200);
    // Optional total request rate, req/s (default: as fast as possible).
    let rate: Option<f64> = args
        .get(2)
        .and_then(|a| a.parse().ok())
        .filter(|r: &f64| *r > 0.0);
    let split = args.get(3).is_some_and(|a| a == "split");
    if split {
        // Before any thread exists, so that every thread inherits it.
        let pinned = std::process::Command::new("taskset")
            .args(["-p", "-c", "0", &std::process::id().to_string()])
            .stdout(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        assert!(pinned, "split mode needs taskset (util-linux)");
    }
    let model_dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/default");
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async move {
        let data = tempfile::tempdir().unwrap();
        let config = ServerConfig {
            addr: "127.0.0.1:0".parse().unwrap(),
            data_dir: data.path().to_path_buf(),
            workers: if split { 0 } else { 1 },
            model_dir: model_dir.clone(),
            ..ServerConfig::default()
        };
        let runner = Arc::new(server::synthesis::OmomoRunner::new(&model_dir));
        let server = Server::start(config.clone(), runner).await.unwrap();
        let db = server::db::open(data.path()).await.unwrap();
        let token = server::auth::create_token(&db, "bench", "bench").await.unwrap().token;
        // Split mode: the job runs in a worker process on the other core.
        let _worker = split.then(|| {
            use std::io::BufRead;
            let mut child = std::process::Command::new("taskset")
                .args(["-c", "1", env!("CARGO_BIN_EXE_omomo"), "worker", "--addr", "127.0.0.1:0", "--workers", "1", "--data-dir"])
                .arg(data.path())
                .arg("--model-dir")
                .arg(&model_dir)
                .env("RAYON_NUM_THREADS", "1")
                .env("OMOMO_QUEUE__POLL_INTERVAL_MS", "50")
                .env("RUST_LOG", "warn")
                .stdout(std::process::Stdio::piped())
                .spawn()
                .expect("spawn omomo worker");
            let mut line = String::new();
            std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
            assert!(line.starts_with("omomo worker on"), "{line:?}");
            KillOnDrop(child)
        });
        let listener = tokio::net::TcpListener::bind(config.addr).await.unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        tokio::spawn(server.serve(listener, std::future::pending()));
        let http = reqwest::Client::new();
        let form = reqwest::multipart::Form::new()
            .part("pose_log", reqwest::multipart::Part::bytes(odometry_csv(4)).file_name("odometry.csv"))
            .part("mesh", reqwest::multipart::Part::bytes(BOX_OBJ.as_bytes().to_vec()).file_name("box.obj"));
        let capture: Value = http
            .post(format!("{base}/v1/captures"))
            .bearer_auth(&token)
            .multipart(form)
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let capture = capture["id"].as_str().unwrap().to_owned();

        // Idle wall time: the faster of two runs (the first also warms up).
        let (_, first) = run_job(&http, &base, &token, &capture, steps).await;
        let (_, second) = run_job(&http, &base, &token, &capture, steps).await;
        let idle = first.min(second);

        // The same job again, its status polled by every client until it
        // succeeds: all load falls while it is queued or running.
        let stop = Arc::new(AtomicBool::new(false));
        let t0 = Instant::now();
        let target: Value = http
            .post(format!("{base}/v1/jobs"))
            .bearer_auth(&token)
            .json(&json!({"capture_id": capture, "sampler": "ddim", "steps": steps, "formats": ["json"]}))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let target = target["id"].as_str().unwrap().to_owned();
        let mut clients = Vec::new();
        for _ in 0..connections {
            let (http, base, token, target, stop) =
                (reqwest::Client::new(), base.clone(), token.clone(), target.clone(), stop.clone());
            clients.push(tokio::spawn(async move {
                let mut latencies = Vec::new();
                let mut errors = 0u64;
                let mut pace = rate.map(|r| {
                    let mut interval =
                        tokio::time::interval(Duration::from_secs_f64(connections as f64 / r));
                    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
                    interval
                });
                while !stop.load(Ordering::Relaxed) {
                    if let Some(pace) = pace.as_mut() {
                        pace.tick().await;
                    }
                    let t = Instant::now();
                    match http.get(format!("{base}/v1/jobs/{target}")).bearer_auth(&token).send().await {
                        Ok(r) if r.status() == 200 => {
                            let _ = r.bytes().await;
                            latencies.push(t.elapsed());
                        }
                        _ => errors += 1,
                    }
                }
                (latencies, errors)
            }));
        }
        let loaded = loop {
            let job: Value = http
                .get(format!("{base}/v1/jobs/{target}"))
                .bearer_auth(&token)
                .send()
                .await
                .unwrap()
                .json()
                .await
                .unwrap();
            if job["state"] == "succeeded" {
                break t0.elapsed();
            }
            assert!(job["state"] != "failed", "{job}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        };
        stop.store(true, Ordering::Relaxed);
        let elapsed = loaded;
        let mut all = Vec::new();
        let mut errors = 0;
        for c in clients {
            let (l, e) = c.await.unwrap();
            all.extend(l);
            errors += e;
        }
        all.sort();
        let paced = rate.map_or("as fast as possible".to_string(), |r| format!("paced at {r:.0} req/s"));
        let mode = if split { "split: API + load on CPU 0, model on CPU 1" } else { "shared cores" };
        println!("GET /v1/jobs/{{id}} with a job running ({connections} connections, {paced}, {mode}, {:.1} s)", elapsed.as_secs_f64());
        println!("| metric | value |");
        println!("|---|---|");
        println!("| requests | {} ({} errors) |", all.len(), errors);
        println!("| throughput | {:.0} req/s |", all.len() as f64 / elapsed.as_secs_f64());
        for (name, p) in [("p50", 0.5), ("p90", 0.9), ("p99", 0.99), ("max", 1.0)] {
            println!("| {name} latency | {:.2} ms |", percentile(&all, p).as_secs_f64() * 1e3);
        }
        println!("| job wall time, idle (ddim {steps}) | {:.2} s |", idle.as_secs_f64());
        println!("| job wall time under this load (ddim {steps}) | {:.2} s |", loaded.as_secs_f64());
        println!("| slowdown under load | {:+.1} % |", (loaded.as_secs_f64() / idle.as_secs_f64() - 1.0) * 100.0);
    });
}
