//! Synthesis over a real socket with the real router, the real OMOMO runner
//! and the shipped model (workers ≥ 1, few DDIM steps): every real ARKit
//! sample is uploaded with a mesh and run as a job, followed by polling and
//! by the SSE stream, and every output file of every drawn sample is
//! downloaded (content type, file name, `ETag`, `Range`, `If-None-Match`,
//! `If-Range`) and read back; samples too short to animate fail with a
//! reason and are never retried; a running job is canceled within one
//! denoising step and frees its worker.
//!
//! Skipped when the shipped model or the shared samples are missing, unless
//! `OMOMO_SHARED_DATA` is set (then they fail loudly).

mod common;

use std::io::Read;
use std::time::{Duration, Instant};

use common::{Client, TestServer, box_obj, odometry_csv, require_model, shared_data, zip_of};
use reqwest::Method;
use reqwest::header::{
    CONTENT_DISPOSITION, CONTENT_RANGE, CONTENT_TYPE, ETAG, IF_NONE_MATCH, IF_RANGE, RANGE,
};
use serde_json::{Value, json};

/// The test binary's jobs compete for the same two cores; run one test at a
/// time so that timings (cancel latency) mean something.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// Drawn motions per job in the sample test.
const SAMPLES: u32 = 2;

/// A real sample as uploaded: upload file name and bytes.
struct Sample {
    name: &'static str,
    bytes: Vec<u8>,
}

/// Every real sample (those present), as a user would upload them.
fn real_samples() -> Vec<Sample> {
    let mut samples = Vec::new();
    let single = [
        ("stray/odometry_husseinhhameed.csv", "odometry.csv"),
        ("stray/odometry_srivabhi22_first40.csv", "odometry.csv"),
        (
            "arkit-data-logger/ARKit_camera_pose_LARR_letters.txt",
            "ARKit_camera_pose_LARR_letters.txt",
        ),
        ("record3d/data.r3d", "data.r3d"),
    ];
    for (path, name) in single {
        if let Some(bytes) = shared_data(&format!("arkit-samples/{path}")) {
            samples.push(Sample { name, bytes });
        }
    }
    if let (Some(poses), Some(frames)) = (
        shared_data("arkit-samples/ios_logger/ARposes.txt"),
        shared_data("arkit-samples/ios_logger/Frames.txt"),
    ) {
        let bytes = zip_of(
            &[
                ("export/ARposes.txt", &poses),
                ("export/Frames.txt", &frames),
            ],
            zip::CompressionMethod::Deflated,
        );
        samples.push(Sample {
            name: "ios_logger_export.zip",
            bytes,
        });
    }
    let cameras = ["60115705957", "60121823099", "60122639828"];
    let files: Vec<(String, Vec<u8>)> = cameras
        .iter()
        .filter_map(|c| {
            let path = format!("cameras/{c}.json");
            shared_data(&format!("arkit-samples/polycam/{path}")).map(|b| (path, b))
        })
        .collect();
    if files.len() == cameras.len() {
        let entries: Vec<(&str, &[u8])> = files
            .iter()
            .map(|(p, b)| (p.as_str(), b.as_slice()))
            .collect();
        samples.push(Sample {
            name: "polycam_export.zip",
            bytes: zip_of(&entries, zip::CompressionMethod::Deflated),
        });
    }
    samples
}

/// One server-sent event.
#[derive(Debug)]
struct SseEvent {
    event: String,
    data: Value,
    at: Instant,
}

/// Reads `GET /v1/jobs/{id}/events` until the server ends the stream.
async fn read_events(client: Client, id: String) -> Vec<SseEvent> {
    let mut response = client
        .request(Method::GET, &format!("/v1/jobs/{id}/events"))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 200);
    assert_eq!(
        response.headers()[CONTENT_TYPE].to_str().unwrap(),
        "text/event-stream"
    );
    let mut buffer = String::new();
    let mut events = Vec::new();
    while let Some(chunk) = tokio::time::timeout(Duration::from_secs(120), response.chunk())
        .await
        .expect("the event stream stalled")
        .unwrap()
    {
        buffer.push_str(std::str::from_utf8(&chunk).unwrap());
        while let Some(end) = buffer.find("\n\n") {
            let block: String = buffer.drain(..end + 2).collect();
            let (mut event, mut data) = (String::new(), String::new());
            for line in block.lines() {
                if let Some(v) = line.strip_prefix("event:") {
                    event = v.trim().to_owned();
                } else if let Some(v) = line.strip_prefix("data:") {
                    data.push_str(v.trim_start());
                }
            }
            if event.is_empty() {
                continue; // keep-alive comment
            }
            let data = serde_json::from_str(&data).unwrap_or_else(|e| panic!("{data}: {e}"));
            events.push(SseEvent {
                event,
                data,
                at: Instant::now(),
            });
        }
    }
    events
}

/// Uploads `pose` with the generated box mesh → the capture JSON.
async fn upload(client: &Client, name: &str, pose: Vec<u8>) -> Value {
    let mesh = box_obj(0.4, 0.3, 0.2).into_bytes();
    let (status, capture) = client.upload(name, pose, "box.obj", mesh, None).await;
    assert_eq!(status, 201, "{name}: {capture}");
    capture
}

/// Frames of the capture's longest segment (what a job animates).
fn longest_segment_frames(capture: &Value) -> u64 {
    capture["report"]["segments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["frames"].as_u64().unwrap())
        .max()
        .unwrap()
}

fn job_id(job: &Value) -> String {
    job["id"].as_str().unwrap().to_owned()
}

/// Frames in an npz's `trans.npy` (its shape is `(frames, 3)`).
fn npz_trans_frames(npz: &[u8]) -> u64 {
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(npz)).unwrap();
    let mut npy = Vec::new();
    archive
        .by_name("trans.npy")
        .expect("the npz has trans.npy")
        .read_to_end(&mut npy)
        .unwrap();
    assert_eq!(&npy[..6], b"\x93NUMPY");
    let header = String::from_utf8_lossy(&npy[10..]).into_owned();
    let shape = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .unwrap_or_else(|| panic!("no shape in {header}"));
    let dims: Vec<&str> = shape.split(',').map(str::trim).collect();
    assert_eq!(dims[1], "3", "trans.npy shape ({shape})");
    dims[0].parse().unwrap()
}

/// Checks a downloaded file's content and returns its frame count.
fn frames_of(format: &str, bytes: &[u8]) -> u64 {
    match format {
        "json" => {
            let doc: Value = serde_json::from_slice(bytes).unwrap();
            let motion = motion_format::read_json(bytes).unwrap();
            assert_eq!(
                doc["frame_count"].as_u64(),
                Some(motion.frame_count() as u64)
            );
            motion.frame_count() as u64
        }
        "glb" => {
            assert_eq!(&bytes[..4], b"glTF", "GLB magic");
            let word = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap());
            assert_eq!(word(4), 2, "glTF version");
            assert_eq!(word(8) as usize, bytes.len(), "GLB length field");
            let json_len = word(12) as usize;
            assert_eq!(&bytes[16..20], b"JSON", "first chunk is JSON");
            let gltf: Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
            assert!(!gltf["animations"].as_array().unwrap().is_empty());
            assert!(!gltf["skins"].as_array().unwrap().is_empty());
            let times = gltf["animations"][0]["samplers"][0]["input"]
                .as_u64()
                .unwrap();
            gltf["accessors"][times as usize]["count"].as_u64().unwrap()
        }
        "bvh" => {
            assert!(bytes.starts_with(b"HIERARCHY"));
            let clip = motion_format::read_bvh(bytes).unwrap();
            assert!((clip.frame_time - 1.0 / 30.0).abs() < 1e-4);
            clip.frames.len() as u64
        }
        "npz" => npz_trans_frames(bytes),
        other => panic!("unexpected format {other}"),
    }
}

/// Downloads every output of a succeeded `job` with its caching and range
/// headers; returns the files as (sample, format, bytes).
async fn download_all(client: &Client, job: &Value) -> Vec<(u32, String, Vec<u8>)> {
    let id = job_id(job);
    let links = job["outputs"].as_array().unwrap();
    assert_eq!(links.len(), SAMPLES as usize * 4, "{job}");
    let mut files = Vec::new();
    for sample in 0..SAMPLES {
        for (format, content_type) in [
            ("json", "application/json"),
            ("glb", "model/gltf-binary"),
            ("bvh", "application/x-bvh"),
            ("npz", "application/x-npz"),
        ] {
            let link = links
                .iter()
                .find(|l| l["format"] == format && l["sample"] == sample)
                .unwrap_or_else(|| panic!("no {format} link for sample {sample}: {job}"));
            let href = link["href"].as_str().unwrap();
            assert_eq!(
                href,
                format!("/v1/jobs/{id}/outputs/{format}?sample={sample}")
            );
            let r = client.request(Method::GET, href).send().await.unwrap();
            assert_eq!(r.status(), 200, "{href}");
            let headers = r.headers().clone();
            let bytes = r.bytes().await.unwrap().to_vec();
            assert_eq!(headers[CONTENT_TYPE], content_type, "{href}");
            assert_eq!(
                headers[CONTENT_DISPOSITION].to_str().unwrap(),
                format!("attachment; filename=\"{id}-sample{sample}.{format}\"")
            );
            let etag = headers[ETAG].to_str().unwrap().to_owned();
            assert_eq!(etag, format!("\"{}\"", server::auth::sha256_hex(&bytes)));
            assert_eq!(link["etag"], etag.as_str());
            assert_eq!(link["bytes"], bytes.len() as u64);

            let get = |name, value: &str| {
                client
                    .request(Method::GET, href)
                    .header(name, value.to_owned())
                    .send()
            };
            let r = get(RANGE, "bytes=4-19").await.unwrap();
            assert_eq!(r.status(), 206, "{href}");
            assert_eq!(
                r.headers()[CONTENT_RANGE].to_str().unwrap(),
                format!("bytes 4-19/{}", bytes.len())
            );
            assert_eq!(r.headers()[ETAG].to_str().unwrap(), etag);
            assert_eq!(r.bytes().await.unwrap().as_ref(), &bytes[4..20]);
            let r = get(RANGE, "bytes=-7").await.unwrap();
            assert_eq!(r.status(), 206);
            assert_eq!(r.bytes().await.unwrap().as_ref(), &bytes[bytes.len() - 7..]);
            let r = get(RANGE, &format!("bytes={}-", bytes.len()))
                .await
                .unwrap();
            assert_eq!(r.status(), 416, "{href}");
            let r = get(IF_NONE_MATCH, &etag).await.unwrap();
            assert_eq!(r.status(), 304, "{href}");
            assert_eq!(r.headers()[ETAG].to_str().unwrap(), etag);
            assert!(r.bytes().await.unwrap().is_empty());
            // A stale If-Range validator gets the whole (new) file.
            let r = client
                .request(Method::GET, href)
                .header(RANGE, "bytes=0-3")
                .header(IF_RANGE, "\"stale\"")
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 200);
            assert_eq!(r.bytes().await.unwrap().len(), bytes.len());
            files.push((sample, format.to_owned(), bytes));
        }
    }
    // A sample the job did not draw is not there.
    let r = client
        .request(
            Method::GET,
            &format!("/v1/jobs/{id}/outputs/json?sample={SAMPLES}"),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    let problem: Value = r.json().await.unwrap();
    assert_eq!(problem["code"], "output_not_found");
    files
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_real_sample_runs_to_downloads_or_fails_with_a_reason() {
    let _one = ONE_AT_A_TIME.lock().await;
    if !require_model() {
        return;
    }
    let samples = real_samples();
    if samples.is_empty() {
        return;
    }
    let server = TestServer::start(1, |_| {}).await;
    let client = Client::new(&server.base, Some(server.token("acme").await));
    let (mut succeeded, mut failed) = (0, 0);
    for sample in samples {
        let t0 = Instant::now();
        let capture = upload(&client, sample.name, sample.bytes).await;
        let frames = longest_segment_frames(&capture);
        let body = json!({"capture_id": capture["id"], "sampler": "ddim", "steps": 2,
            "samples": SAMPLES, "seed": 11});
        let (status, job) = client.post_json("/v1/jobs", &body).await;
        if frames < 30 {
            // Too short for the model: refused at submit, before any queueing.
            assert_eq!(status, 422, "{}: {job}", sample.name);
            assert_eq!(job["code"], "capture_too_short", "{job}");
            let detail = job["detail"].as_str().unwrap();
            assert!(detail.contains(&format!("{frames} frames")), "{detail}");
            failed += 1;
            eprintln!(
                "{}: {frames} frames, refused in {:?}",
                sample.name,
                t0.elapsed()
            );
            continue;
        }
        assert_eq!(status, 202, "{}: {job}", sample.name);
        let id = job_id(&job);
        let sse = tokio::spawn(read_events(client.clone(), id.clone()));
        let polled = client
            .wait_job(&id, Duration::from_secs(180), |j| {
                j["state"] != "queued" && j["state"] != "running"
            })
            .await;
        let events = sse.await.unwrap();
        let last = events.last().unwrap();
        assert_eq!(events[0].event, "job", "{}", sample.name);
        assert_eq!(last.event, "job", "the stream ends with the final job");
        assert_eq!(last.data, polled, "SSE and polling agree on the result");
        assert_eq!(polled["attempts"], 1, "{}: {polled}", sample.name);
        assert_eq!(polled["state"], "succeeded", "{}: {polled}", sample.name);
        assert!(polled["error"].is_null(), "{polled}");
        let progress: Vec<&SseEvent> = events.iter().filter(|e| e.event == "progress").collect();
        assert!(
            progress.iter().any(|e| e.data["stage"] == "body"),
            "{}: progress events cover the body stage: {events:?}",
            sample.name
        );
        let percents: Vec<f64> = progress
            .iter()
            .map(|e| e.data["percent"].as_f64().unwrap())
            .collect();
        assert!(
            percents.windows(2).all(|w| w[0] <= w[1]),
            "{}: progress only goes up: {percents:?}",
            sample.name
        );
        assert!(
            events
                .iter()
                .any(|e| e.event == "job" && e.data["state"] == "running"),
            "{}: the stream reports the running state",
            sample.name
        );
        let files = download_all(&client, &polled).await;
        for (s, format, bytes) in &files {
            assert_eq!(
                frames_of(format, bytes),
                frames,
                "{}: sample {s} {format} animates the whole segment",
                sample.name
            );
        }
        let json_of = |s: u32| &files.iter().find(|f| f.0 == s && f.1 == "json").unwrap().2;
        assert_ne!(json_of(0), json_of(1), "the two samples are distinct draws");
        succeeded += 1;
        eprintln!(
            "{}: {frames} frames, {} progress events, done with downloads in {:?}",
            sample.name,
            progress.len(),
            t0.elapsed()
        );
    }
    if std::env::var_os("OMOMO_SHARED_DATA").is_some() {
        // All six samples are there: three long enough, three too short.
        assert_eq!((succeeded, failed), (3, 3));
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn canceling_a_running_job_stops_it_within_a_denoising_step() {
    let _one = ONE_AT_A_TIME.lock().await;
    if !require_model() {
        return;
    }
    let server = TestServer::start(1, |_| {}).await;
    let client = Client::new(&server.base, Some(server.token("acme").await));
    let capture = upload(&client, "odometry.csv", odometry_csv(40)).await;
    // DDIM-50 on 40 s: far longer than the test waits for the cancel.
    let body = json!({"capture_id": capture["id"], "sampler": "ddim", "steps": 50, "seed": 5});
    let (status, job) = client.post_json("/v1/jobs", &body).await;
    assert_eq!(status, 202, "{job}");
    let id = job_id(&job);
    let sse = tokio::spawn(read_events(client.clone(), id.clone()));
    let running = client
        .wait_job(&id, Duration::from_secs(60), |j| {
            j["state"] == "running"
                && j["progress"]["stage"] == "hands"
                && j["progress"]["step"].as_u64() >= Some(20)
        })
        .await;
    assert_eq!(running["progress"]["steps"], 50, "{running}");
    let t_cancel = Instant::now();
    let r = client
        .request(Method::POST, &format!("/v1/jobs/{id}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202, "a running job is asked to stop");
    let asked: Value = r.json().await.unwrap();
    assert_eq!(asked["cancel_requested"], true, "{asked}");
    let events = sse.await.unwrap();
    let last = events.last().unwrap();
    assert_eq!(last.event, "job");
    assert_eq!(last.data["state"], "canceled", "{:?}", last.data);
    let latency = last.at - t_cancel;

    // One denoising step, measured over consecutive progress events of one
    // stage and window before the cancel.
    let before: Vec<&SseEvent> = events
        .iter()
        .filter(|e| e.event == "progress" && e.at < t_cancel)
        .collect();
    let (mut spent, mut steps) = (Duration::ZERO, 0u32);
    for pair in before.windows(2) {
        let (a, b) = (&pair[0].data, &pair[1].data);
        let (sa, sb) = (a["step"].as_u64().unwrap(), b["step"].as_u64().unwrap());
        if a["stage"] == b["stage"] && a["window"] == b["window"] && sb > sa {
            spent += pair[1].at - pair[0].at;
            steps += (sb - sa) as u32;
        }
    }
    assert!(steps > 0, "steps advanced before the cancel: {before:?}");
    let step = spent / steps;
    eprintln!("cancel latency {latency:?}, one denoising step {step:?}");
    // The runner checks the flag between steps; the rest is the database
    // write and the event (generous for a shared two-core machine).
    assert!(
        latency <= step + Duration::from_millis(1500),
        "canceled {latency:?} after the request, one step is {step:?}"
    );
    let after: Vec<&Value> = events
        .iter()
        .filter(|e| e.event == "progress" && e.at > t_cancel + step * 2)
        .map(|e| &e.data)
        .collect();
    assert!(
        after.len() <= 1,
        "progress went on after the cancel: {after:?}"
    );

    // Final and never retried: still canceled, one attempt, no outputs.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let (_, job) = client.get_json(&format!("/v1/jobs/{id}")).await;
    assert_eq!(job["state"], "canceled", "{job}");
    assert_eq!(job["attempts"], 1, "{job}");
    assert!(job["outputs"].as_array().unwrap().is_empty());
    assert!(job["finished_at"].is_string(), "{job}");
    // It tells where it stopped: the stage and (at least) the progress it
    // had when the cancel was asked for, not where it was before it ran.
    let stopped_at = &job["progress"];
    assert!(
        ["hands", "contact", "body"].contains(&stopped_at["stage"].as_str().unwrap()),
        "{job}"
    );
    let percent = |p: &Value| p["percent"].as_f64().unwrap();
    assert!(
        percent(stopped_at) >= percent(&asked["progress"]) && percent(stopped_at) < 100.0,
        "stopped at {stopped_at}, asked at {}",
        asked["progress"]
    );
    let (status, problem) = client
        .post_json(&format!("/v1/jobs/{id}/cancel"), &json!({}))
        .await;
    assert_eq!(
        (status, problem["code"].as_str()),
        (409, Some("job_finished"))
    );

    // The single worker is free again: a short job runs to the end.
    let short = upload(&client, "odometry.csv", odometry_csv(2)).await;
    let body = json!({"capture_id": short["id"], "steps": 2, "formats": ["json"]});
    let (_, next) = client.post_json("/v1/jobs", &body).await;
    let next = client
        .wait_job(&job_id(&next), Duration::from_secs(60), |j| {
            j["state"] == "succeeded" || j["state"] == "failed"
        })
        .await;
    assert_eq!(next["state"], "succeeded", "{next}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn captures_the_model_cannot_use_are_refused_at_submit_with_the_reason() {
    let _one = ONE_AT_A_TIME.lock().await;
    if !require_model() {
        return;
    }
    let server = TestServer::start(1, |_| {}).await;
    let client = Client::new(&server.base, Some(server.token("acme").await));
    // Half a second (15 frames) is shorter than the model's minimum.
    let mut pose = String::from("timestamp, frame, x, y, z, qx, qy, qz, qw\n");
    for i in 0..15 {
        let t = 1000.0 + f64::from(i) / 30.0;
        pose.push_str(&format!("{t:.6},{i},0.0,1.0,0.0,1.0,0.0,0.0,0.0\n"));
    }
    let short = upload(&client, "odometry.csv", pose.into_bytes()).await;
    let long = upload(&client, "odometry.csv", odometry_csv(3)).await;
    let segments = long["report"]["segments"].as_array().unwrap().len();
    let cases = [
        (
            json!({"capture_id": short["id"], "steps": 2}),
            "capture_too_short",
            "15 frames",
        ),
        (
            json!({"capture_id": long["id"], "steps": 2, "segment": segments}),
            "invalid_segment",
            "segment",
        ),
    ];
    for (body, code, says) in cases {
        // Refused at submit with the reason: no job is made, nothing queued.
        let (status, problem) = client.post_json("/v1/jobs", &body).await;
        assert_eq!(status, 422, "{body}: {problem}");
        assert_eq!(problem["code"], code, "{problem}");
        let detail = problem["detail"].as_str().unwrap();
        assert!(detail.contains(says), "{code}: {detail}");
    }
    let (_, list) = client.get_json("/v1/jobs").await;
    assert!(list["items"].as_array().unwrap().is_empty(), "{list}");
    server.stop().await;
}
