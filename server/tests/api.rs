//! The HTTP API over a real socket, with the real OMOMO runner: uploads of
//! the real ARKit samples, a table of bad requests, tenant isolation on
//! every route, idempotency, pagination, queue caps, and 20 concurrent
//! uploads and jobs. These tests run no synthesis (workers = 0: jobs are
//! accepted and queued, nothing runs them), so they need neither the model
//! to be fast nor any GPU; `synthesis.rs` and `durability.rs` run jobs.

mod common;

use common::{Client, TestServer, box_obj, odometry_csv, shared_data, zip_of};
use reqwest::Method;
use reqwest::multipart::{Form, Part};
use serde_json::{Value, json};

async fn upload_box(client: &Client) -> String {
    let (status, body) = client
        .upload(
            "odometry.csv",
            odometry_csv(3),
            "box.obj",
            box_obj(0.4, 0.3, 0.2).into_bytes(),
            None,
        )
        .await;
    assert_eq!(status, 201, "{body}");
    body["id"].as_str().unwrap().to_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_arkit_samples_upload_with_their_reports() {
    let server = TestServer::start(0, |_| {}).await;
    let client = Client::new(&server.base, Some(server.token("acme").await));
    let mesh = box_obj(0.4, 0.3, 0.2).into_bytes();
    let offset = br#"{"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl",
        "translation": [0.0, 0.05, 0.2], "rotation": [0, 0, 0, 1]}"#;
    // (upload name, files in the upload, expected format)
    let mut cases: Vec<(&str, Vec<u8>, &str)> = Vec::new();
    if let Some(b) = shared_data("arkit-samples/stray/odometry_husseinhhameed.csv") {
        cases.push(("odometry.csv", b, "stray-scanner"));
    }
    if let Some(b) =
        shared_data("arkit-samples/arkit-data-logger/ARKit_camera_pose_LARR_letters.txt")
    {
        cases.push(("ARKit_camera_pose_LARR_letters.txt", b, "arkit-data-logger"));
    }
    if let Some(b) = shared_data("arkit-samples/record3d/data.r3d") {
        cases.push(("data.r3d", b, "record3d"));
    }
    if let (Some(poses), Some(frames)) = (
        shared_data("arkit-samples/ios_logger/ARposes.txt"),
        shared_data("arkit-samples/ios_logger/Frames.txt"),
    ) {
        let zip = zip_of(
            &[
                ("export/ARposes.txt", &poses),
                ("export/Frames.txt", &frames),
            ],
            zip::CompressionMethod::Deflated,
        );
        cases.push(("ios_logger_export.zip", zip, "ios-logger"));
    }
    for (name, bytes, format) in cases {
        let form = Form::new()
            .part(
                "pose_log",
                Part::bytes(bytes.clone()).file_name(name.to_owned()),
            )
            .part("mesh", Part::bytes(mesh.clone()).file_name("box.obj"))
            .part(
                "offset",
                Part::bytes(offset.to_vec()).file_name("offset.json"),
            );
        let r = client
            .request(Method::POST, "/v1/captures")
            .multipart(form)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        let location = r
            .headers()
            .get("location")
            .map(|v| v.to_str().unwrap().to_owned());
        let body: Value = r.json().await.unwrap();
        assert_eq!(status, 201, "{name}: {body}");
        assert_eq!(body["report"]["format"], format, "{name}: {body}");
        assert_eq!(body["pose_log"]["bytes"], bytes.len() as u64);
        assert_eq!(body["offset"]["name"], "offset.json");
        assert!(body["frames"].as_u64().unwrap() >= 2, "{name}: {body}");
        let location = location.unwrap();
        assert_eq!(
            location,
            format!("/v1/captures/{}", body["id"].as_str().unwrap())
        );
        let (status, again) = client.get_json(&location).await;
        assert_eq!(status, 200);
        assert_eq!(again, body, "GET returns what POST returned");
    }
    server.stop().await;
}

/// The synthetic Record3D box carry of `tools/gen_object_frame_fixtures.py`
/// through the API: gravity comes from the object at rest, the mesh's up
/// axis is the one asked for (`mesh_up_axis`, or its alias `mesh_up`) or the
/// one seen at rest, and the report says so.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn uploads_take_gravity_from_the_object_and_report_the_mesh_up_axis() {
    let server = TestServer::start(0, |_| {}).await;
    let client = Client::new(&server.base, Some(server.token("acme").await));
    let fixture = |name: &str| {
        std::fs::read(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../capture-format/tests/fixtures/object_frame")
                .join(name),
        )
        .unwrap()
    };
    for (options, up_axis, source) in [
        (None, "z", "detected_at_rest"),
        (Some(r#"{"mesh_up_axis": "auto"}"#), "z", "detected_at_rest"),
        (Some(r#"{"mesh_up": "z"}"#), "z", "given"),
        (Some(r#"{"mesh_up_axis": "y"}"#), "y", "given"),
    ] {
        let mut form = Form::new()
            .part(
                "pose_log",
                Part::bytes(fixture("capture.r3d")).file_name("capture.r3d"),
            )
            .part(
                "mesh",
                Part::bytes(fixture("box_zup.obj")).file_name("box_zup.obj"),
            )
            .part(
                "offset",
                Part::bytes(fixture("offset_box_zup.json")).file_name("offset.json"),
            );
        if let Some(options) = options {
            form = form.part("options", Part::text(options));
        }
        let r = client
            .request(Method::POST, "/v1/captures")
            .multipart(form)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        let body: Value = r.json().await.unwrap();
        assert_eq!(status, 201, "{options:?}: {body}");
        let report = &body["report"];
        assert_eq!(report["mesh"]["up_axis"], up_axis, "{options:?}: {report}");
        assert_eq!(report["mesh"]["up_axis_source"], source, "{options:?}");
        let gravity = &report["gravity"];
        if up_axis == "z" {
            assert_eq!(gravity["method"], "object_at_rest", "{gravity}");
            assert_eq!(gravity["rest_time_s"], 0.0);
            let disagreement = gravity["camera_disagreement_deg"].as_f64().unwrap();
            assert!((10.0..11.5).contains(&disagreement), "{gravity}");
        } else {
            // Told the box is y up, the object says up is its +y axis,
            // which the camera estimate contradicts by far: the report warns.
            let warned = report["warnings"]
                .as_array()
                .unwrap()
                .iter()
                .any(|w| w.as_str().unwrap().contains("camera's image-up estimate"));
            assert!(warned, "{report}");
        }
    }
    // The oldest Stray layout in GL axes: detected from the data, or forced.
    let stray = std::fs::read(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../capture-format/tests/fixtures/poselog/stray7_gl/export/odometry.csv"),
    )
    .unwrap();
    for (options, expected) in [
        (None, "read as GL (ARKit) camera axes"),
        (Some(r#"{"camera_axes": "cv"}"#), "(caller override)"),
    ] {
        let (status, body) = client
            .upload(
                "odometry.csv",
                stray.clone(),
                "box_zup.obj",
                fixture("box_zup.obj"),
                options,
            )
            .await;
        assert_eq!(status, 201, "{body}");
        let conventions = body["report"]["conventions"].as_str().unwrap();
        assert!(conventions.contains(expected), "{options:?}: {conventions}");
    }
    server.stop().await;
}

/// One bad request and the answer it must get.
struct BadCase {
    what: &'static str,
    request: reqwest::RequestBuilder,
    status: u16,
    code: &'static str,
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_get_their_specific_status_and_code() {
    let server = TestServer::start(0, |c| {
        c.limits.max_upload_bytes = 256 << 10;
        c.limits.max_mesh_bytes = 16 << 10;
        c.limits.max_queued_jobs_per_tenant = 2;
    })
    .await;
    let client = Client::new(&server.base, Some(server.token("acme").await));
    let anonymous = Client::new(&server.base, None);
    let capture = upload_box(&client).await;
    // One canceled job, then two queued ones: the queue (limit 2) is full.
    let (_, canceled) = client
        .post_json("/v1/jobs", &json!({"capture_id": capture}))
        .await;
    let canceled_id = canceled["id"].as_str().unwrap().to_owned();
    client
        .request(Method::POST, &format!("/v1/jobs/{canceled_id}/cancel"))
        .send()
        .await
        .unwrap();
    let (_, queued) = client
        .post_json("/v1/jobs", &json!({"capture_id": capture}))
        .await;
    let queued_id = queued["id"].as_str().unwrap().to_owned();
    let (status, _) = client
        .post_json("/v1/jobs", &json!({"capture_id": capture}))
        .await;
    assert_eq!(status, 202);

    let mesh = || Part::bytes(box_obj(0.4, 0.3, 0.2).into_bytes()).file_name("box.obj");
    let pose = || Part::bytes(odometry_csv(3)).file_name("odometry.csv");
    let upload = |form: Form| client.request(Method::POST, "/v1/captures").multipart(form);
    let zip_slip = zip_of(
        &[("../../etc/odometry.csv", &odometry_csv(3))],
        zip::CompressionMethod::Stored,
    );
    let zeros = vec![0u8; 8 << 20];
    let zip_bomb = zip_of(
        &[("odometry.csv", &zeros)],
        zip::CompressionMethod::Deflated,
    );
    assert!(
        zip_bomb.len() < 256 << 10,
        "the bomb itself is small: {}",
        zip_bomb.len()
    );

    let cases = vec![
        BadCase {
            what: "no token",
            request: anonymous.request(Method::GET, "/v1/jobs"),
            status: 401,
            code: "unauthorized",
        },
        BadCase {
            what: "unknown token",
            request: Client::new(&server.base, Some("omomo_nope".into()))
                .request(Method::GET, "/v1/jobs"),
            status: 401,
            code: "unauthorized",
        },
        BadCase {
            what: "upload as JSON",
            request: client
                .request(Method::POST, "/v1/captures")
                .json(&json!({"pose_log": "x"})),
            status: 415,
            code: "unsupported_media_type",
        },
        BadCase {
            what: "missing mesh part",
            request: upload(Form::new().part("pose_log", pose())),
            status: 400,
            code: "missing_part",
        },
        BadCase {
            what: "unknown part",
            request: upload(
                Form::new()
                    .part("pose_log", pose())
                    .part("mesh", mesh())
                    .part("video", pose()),
            ),
            status: 400,
            code: "unknown_part",
        },
        BadCase {
            what: "oversize upload",
            request: upload(
                Form::new()
                    .part(
                        "pose_log",
                        Part::bytes(vec![b'x'; 300 << 10]).file_name("odometry.csv"),
                    )
                    .part("mesh", mesh()),
            ),
            status: 413,
            code: "upload_too_large",
        },
        BadCase {
            what: "oversize mesh",
            request: upload(Form::new().part("pose_log", pose()).part(
                "mesh",
                Part::bytes(vec![b' '; 20 << 10]).file_name("box.obj"),
            )),
            status: 413,
            code: "mesh_too_large",
        },
        BadCase {
            what: "zip slip",
            request: upload(
                Form::new()
                    .part("pose_log", Part::bytes(zip_slip).file_name("export.zip"))
                    .part("mesh", mesh()),
            ),
            status: 422,
            code: "zip_unsafe_path",
        },
        BadCase {
            what: "zip bomb",
            request: upload(
                Form::new()
                    .part("pose_log", Part::bytes(zip_bomb).file_name("export.zip"))
                    .part("mesh", mesh()),
            ),
            status: 422,
            code: "zip_bomb",
        },
        BadCase {
            what: "unknown pose-log format",
            request: upload(
                Form::new()
                    .part(
                        "pose_log",
                        Part::bytes(b"hello world\n".to_vec()).file_name("notes.txt"),
                    )
                    .part("mesh", mesh()),
            ),
            status: 422,
            code: "unknown_format",
        },
        BadCase {
            what: "unknown mesh format",
            request: upload(
                Form::new()
                    .part("pose_log", pose())
                    .part("mesh", Part::bytes(b"1 2 3".to_vec()).file_name("box.xyz")),
            ),
            status: 422,
            code: "unknown_mesh_format",
        },
        BadCase {
            what: "malformed options JSON",
            request: upload(
                Form::new()
                    .part("pose_log", pose())
                    .part("mesh", mesh())
                    .part("options", Part::text("{oops")),
            ),
            status: 400,
            code: "malformed_json",
        },
        BadCase {
            what: "unknown option",
            request: upload(
                Form::new()
                    .part("pose_log", pose())
                    .part("mesh", mesh())
                    .part("options", Part::text(r#"{"fps": 60}"#)),
            ),
            status: 422,
            code: "invalid_options",
        },
        BadCase {
            what: "unknown mesh up axis",
            request: upload(
                Form::new()
                    .part("pose_log", pose())
                    .part("mesh", mesh())
                    .part("options", Part::text(r#"{"mesh_up_axis": "x"}"#)),
            ),
            status: 422,
            code: "invalid_options",
        },
        BadCase {
            what: "unknown camera axes",
            request: upload(
                Form::new()
                    .part("pose_log", pose())
                    .part("mesh", mesh())
                    .part("options", Part::text(r#"{"camera_axes": "sideways"}"#)),
            ),
            status: 422,
            code: "invalid_options",
        },
        BadCase {
            what: "malformed job JSON",
            request: client
                .request(Method::POST, "/v1/jobs")
                .header("content-type", "application/json")
                .body("{\"capture_id\": "),
            status: 400,
            code: "malformed_json",
        },
        BadCase {
            what: "job as form data",
            request: client
                .request(Method::POST, "/v1/jobs")
                .body("capture_id=x"),
            status: 415,
            code: "unsupported_media_type",
        },
        BadCase {
            what: "unknown job field",
            request: client
                .request(Method::POST, "/v1/jobs")
                .json(&json!({"capture_id": capture, "speed": 2})),
            status: 422,
            code: "invalid_request",
        },
        BadCase {
            what: "unknown capture",
            request: client
                .request(Method::POST, "/v1/jobs")
                .json(&json!({"capture_id": "cap_nope"})),
            status: 404,
            code: "capture_not_found",
        },
        BadCase {
            what: "too many samples",
            request: client
                .request(Method::POST, "/v1/jobs")
                .json(&json!({"capture_id": capture, "samples": 1000})),
            status: 422,
            code: "invalid_samples",
        },
        BadCase {
            what: "unknown model",
            request: client
                .request(Method::POST, "/v1/jobs")
                .json(&json!({"capture_id": capture, "model": "gpt"})),
            status: 422,
            code: "unknown_model",
        },
        BadCase {
            what: "queue full",
            request: client
                .request(Method::POST, "/v1/jobs")
                .json(&json!({"capture_id": capture})),
            status: 429,
            code: "queue_full",
        },
        BadCase {
            what: "unknown job",
            request: client.request(Method::GET, "/v1/jobs/job_01NOPE"),
            status: 404,
            code: "job_not_found",
        },
        BadCase {
            what: "unknown capture id",
            request: client.request(Method::GET, "/v1/captures/cap_01NOPE"),
            status: 404,
            code: "capture_not_found",
        },
        BadCase {
            what: "bad page size",
            request: client.request(Method::GET, "/v1/jobs?limit=0"),
            status: 400,
            code: "invalid_query",
        },
        BadCase {
            what: "unknown query parameter",
            request: client.request(Method::GET, "/v1/jobs?colour=red"),
            status: 400,
            code: "invalid_query",
        },
        BadCase {
            what: "output of a queued job",
            request: client.request(Method::GET, &format!("/v1/jobs/{queued_id}/outputs/glb")),
            status: 409,
            code: "job_not_succeeded",
        },
        BadCase {
            what: "unknown output format",
            request: client.request(Method::GET, &format!("/v1/jobs/{queued_id}/outputs/fbx")),
            status: 404,
            code: "unknown_output_format",
        },
        BadCase {
            what: "cancel a canceled job",
            request: client.request(Method::POST, &format!("/v1/jobs/{canceled_id}/cancel")),
            status: 409,
            code: "job_finished",
        },
        BadCase {
            what: "capture in use",
            request: client.request(Method::DELETE, &format!("/v1/captures/{capture}")),
            status: 409,
            code: "capture_in_use",
        },
        BadCase {
            what: "unknown route",
            request: client.request(Method::GET, "/v2/everything"),
            status: 404,
            code: "route_not_found",
        },
        BadCase {
            what: "wrong method",
            request: client.request(Method::DELETE, "/v1/jobs"),
            status: 405,
            code: "method_not_allowed",
        },
    ];
    for case in cases {
        let response = case.request.send().await.unwrap();
        let status = response.status().as_u16();
        let content_type = response.headers().get("content-type").cloned();
        let retry_after = response.headers().get("retry-after").cloned();
        let body: Value = response.json().await.unwrap_or(Value::Null);
        assert_eq!(
            (status, body["code"].as_str()),
            (case.status, Some(case.code)),
            "{}: {body}",
            case.what
        );
        assert_eq!(
            content_type.unwrap(),
            "application/problem+json",
            "{}",
            case.what
        );
        assert_eq!(body["status"], case.status, "{}", case.what);
        assert_eq!(body["type"], format!("urn:omomo:problem:{}", case.code));
        assert!(
            !body["detail"].as_str().unwrap().is_empty(),
            "{}",
            case.what
        );
        if case.status == 429 {
            assert_eq!(retry_after.unwrap(), "30", "{}", case.what);
        }
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn another_tenant_gets_404_on_every_route() {
    let server = TestServer::start(0, |_| {}).await;
    let alice = Client::new(&server.base, Some(server.token("alice").await));
    let bob = Client::new(&server.base, Some(server.token("bob").await));
    let capture = upload_box(&alice).await;
    let (status, job) = alice
        .post_json("/v1/jobs", &json!({"capture_id": capture}))
        .await;
    assert_eq!(status, 202);
    let job = job["id"].as_str().unwrap();
    let routes = [
        (
            Method::GET,
            format!("/v1/captures/{capture}"),
            "capture_not_found",
        ),
        (
            Method::DELETE,
            format!("/v1/captures/{capture}"),
            "capture_not_found",
        ),
        (Method::GET, format!("/v1/jobs/{job}"), "job_not_found"),
        (
            Method::POST,
            format!("/v1/jobs/{job}/cancel"),
            "job_not_found",
        ),
        (
            Method::GET,
            format!("/v1/jobs/{job}/events"),
            "job_not_found",
        ),
        (
            Method::GET,
            format!("/v1/jobs/{job}/outputs/json"),
            "job_not_found",
        ),
    ];
    for (method, path, code) in routes {
        let r = bob.request(method.clone(), &path).send().await.unwrap();
        let status = r.status().as_u16();
        let body: Value = r.json().await.unwrap();
        assert_eq!(
            (status, body["code"].as_str()),
            (404, Some(code)),
            "{method} {path}: {body}"
        );
    }
    let (status, body) = bob
        .post_json("/v1/jobs", &json!({"capture_id": capture}))
        .await;
    assert_eq!(
        (status, body["code"].as_str()),
        (404, Some("capture_not_found"))
    );
    let (_, list) = bob.get_json("/v1/jobs").await;
    assert_eq!(list["items"], json!([]));
    // Alice still sees everything, unchanged by Bob's attempts.
    let (status, mine) = alice.get_json(&format!("/v1/jobs/{job}")).await;
    assert_eq!((status, mine["state"].as_str()), (200, Some("queued")));
    let (status, _) = alice.get_json(&format!("/v1/captures/{capture}")).await;
    assert_eq!(status, 200);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idempotency_keys_make_retries_safe_even_when_concurrent() {
    let server = TestServer::start(0, |_| {}).await;
    let client = Client::new(&server.base, Some(server.token("acme").await));
    let capture = upload_box(&client).await;
    let body = json!({"capture_id": capture, "sampler": "ddim", "steps": 10, "seed": 3});
    let send = |key: &'static str, body: Value| {
        let client = client.clone();
        async move {
            let r = client
                .request(Method::POST, "/v1/jobs")
                .header("Idempotency-Key", key)
                .json(&body)
                .send()
                .await
                .unwrap();
            let replayed = r.headers().contains_key("idempotent-replayed");
            let status = r.status().as_u16();
            let job: Value = r.json().await.unwrap();
            (status, replayed, job)
        }
    };
    let (status, replayed, first) = send("retry-1", body.clone()).await;
    assert_eq!((status, replayed), (202, false));
    let (status, replayed, second) = send("retry-1", body.clone()).await;
    assert_eq!((status, replayed), (202, true));
    assert_eq!(first["id"], second["id"]);
    // Ten concurrent submits with a fresh key make exactly one job.
    let results = futures::future::join_all((0..10).map(|_| send("retry-2", body.clone()))).await;
    let ids: std::collections::BTreeSet<String> = results
        .iter()
        .map(|(_, _, j)| j["id"].as_str().unwrap().to_owned())
        .collect();
    assert_eq!(ids.len(), 1, "{results:?}");
    assert_eq!(
        results.iter().filter(|(_, replayed, _)| !replayed).count(),
        1
    );
    // The same key with another body is refused.
    let (status, _, problem) = send("retry-1", json!({"capture_id": capture, "seed": 4})).await;
    assert_eq!(
        (status, problem["code"].as_str()),
        (422, Some("idempotency_key_reused"))
    );
    let (_, list) = client.get_json("/v1/jobs?limit=100").await;
    assert_eq!(list["items"].as_array().unwrap().len(), 2);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_lists_page_newest_first_and_filter_by_state() {
    let server = TestServer::start(0, |c| c.limits.max_queued_jobs_per_tenant = 100).await;
    let client = Client::new(&server.base, Some(server.token("acme").await));
    let capture = upload_box(&client).await;
    let mut ids = Vec::new();
    for seed in 0..5 {
        let (status, job) = client
            .post_json("/v1/jobs", &json!({"capture_id": capture, "seed": seed}))
            .await;
        assert_eq!(status, 202);
        assert_eq!(job["parameters"]["seed"], seed);
        assert_eq!(job["progress"]["queue_position"], seed + 1);
        ids.push(job["id"].as_str().unwrap().to_owned());
    }
    client
        .request(Method::POST, &format!("/v1/jobs/{}/cancel", ids[1]))
        .send()
        .await
        .unwrap();
    let mut seen = Vec::new();
    let mut path = "/v1/jobs?limit=2".to_owned();
    loop {
        let (status, page) = client.get_json(&path).await;
        assert_eq!(status, 200, "{page}");
        let items = page["items"].as_array().unwrap();
        assert!(items.len() <= 2);
        seen.extend(items.iter().map(|j| j["id"].as_str().unwrap().to_owned()));
        match page["next_after"].as_str() {
            Some(cursor) => path = format!("/v1/jobs?limit=2&after={cursor}"),
            None => break,
        }
    }
    let newest_first: Vec<String> = ids.iter().rev().cloned().collect();
    assert_eq!(seen, newest_first);
    let (_, canceled) = client.get_json("/v1/jobs?state=canceled").await;
    let canceled: Vec<&str> = canceled["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["id"].as_str().unwrap())
        .collect();
    assert_eq!(canceled, vec![ids[1].as_str()]);
    // Canceling job 1 moved the later jobs up the queue.
    let (_, last) = client.get_json(&format!("/v1/jobs/{}", ids[4])).await;
    assert_eq!(last["progress"]["queue_position"], 4);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_concurrent_uploads_and_jobs_lose_nothing() {
    let server = TestServer::start(0, |c| c.limits.max_queued_jobs_per_tenant = 100).await;
    let client = Client::new(&server.base, Some(server.token("acme").await));
    let tasks = (0..20).map(|i| {
        let client = client.clone();
        async move {
            let (status, capture) = client
                .upload(
                    "odometry.csv",
                    odometry_csv(2 + i % 3),
                    "box.obj",
                    box_obj(0.4, 0.3, 0.2).into_bytes(),
                    None,
                )
                .await;
            assert_eq!(status, 201, "{capture}");
            let capture = capture["id"].as_str().unwrap().to_owned();
            let (status, job) = client
                .post_json("/v1/jobs", &json!({"capture_id": capture, "seed": i}))
                .await;
            assert_eq!(status, 202, "{job}");
            (capture, job["id"].as_str().unwrap().to_owned())
        }
    });
    let made = futures::future::join_all(tasks).await;
    let (_, list) = client.get_json("/v1/jobs?limit=100").await;
    let listed: std::collections::BTreeSet<&str> = list["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["id"].as_str().unwrap())
        .collect();
    assert_eq!(listed.len(), 20);
    for (capture, job) in &made {
        assert!(listed.contains(job.as_str()));
        let (status, body) = client.get_json(&format!("/v1/captures/{capture}")).await;
        assert_eq!(status, 200, "{body}");
    }
    // Every job is in the durable queue exactly once.
    let db = server::db::open(server.data.path()).await.unwrap();
    let queued: i64 = sqlx_count(&db, "SELECT COUNT(*) FROM Jobs WHERE status = 'Pending'").await;
    assert_eq!(queued, 20);
    let positions: std::collections::BTreeSet<u64> = list["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["progress"]["queue_position"].as_u64().unwrap())
        .collect();
    assert_eq!(positions, (1..=20).collect());
    server.stop().await;
}

async fn sqlx_count(db: &server::db::Db, sql: &'static str) -> i64 {
    sqlx::query_scalar(sql)
        .fetch_one(db.as_sqlite().unwrap())
        .await
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_metrics_and_openapi_need_no_token() {
    let server = TestServer::start(0, |_| {}).await;
    let anonymous = Client::new(&server.base, None);
    let (status, health) = anonymous.get_json("/healthz").await;
    assert_eq!((status, health["status"].as_str()), (200, Some("ok")));
    let (status, ready) = anonymous.get_json("/readyz").await;
    assert!(status == 200 || status == 503, "{ready}");
    assert!(
        ready["checks"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c == "database: ok (sqlite)")
    );
    let (status, doc) = anonymous.get_json("/openapi.json").await;
    assert_eq!(status, 200);
    assert_eq!(doc, serde_json::to_value(server::openapi()).unwrap());
    let client = Client::new(&server.base, Some(server.token("acme").await));
    upload_box(&client).await;
    let metrics = anonymous
        .request(Method::GET, "/metrics")
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        metrics.contains("omomo_jobs{state=\"queued\"} 0"),
        "{metrics}"
    );
    assert!(
        metrics.contains(
            "omomo_http_requests_total{method=\"POST\",route=\"/v1/captures\",status=\"201\"} 1"
        ),
        "{metrics}"
    );
    assert!(metrics.contains(
        "omomo_http_request_duration_seconds_bucket{route=\"/v1/captures\",le=\"+Inf\"} 1"
    ));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dev_mode_serves_tokenless_requests_as_tenant_dev() {
    let server = TestServer::start(0, |c| c.dev = true).await;
    let anonymous = Client::new(&server.base, None);
    let capture = upload_box(&anonymous).await;
    let (status, _) = anonymous.get_json(&format!("/v1/captures/{capture}")).await;
    assert_eq!(status, 200);
    // A real token of another tenant does not see the dev tenant's capture.
    let other = Client::new(&server.base, Some(server.token("acme").await));
    let (status, _) = other.get_json(&format!("/v1/captures/{capture}")).await;
    assert_eq!(status, 404);
    server.stop().await;
}
