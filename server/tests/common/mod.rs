//! Shared helpers of the server's integration tests: an in-process server
//! on a real socket, the real `omomo` binary as a child process, tokens,
//! sample files and a generated box mesh.
#![allow(dead_code)]

pub mod services;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use reqwest::multipart::{Form, Part};
use serde_json::Value;
use server::{Server, ServerConfig};

/// Whether the shipped model bundle is there; a missing bundle skips the
/// test quietly, or fails it when `OMOMO_SHARED_DATA` is set (CI).
pub fn require_model() -> bool {
    if model_present() {
        return true;
    }
    if std::env::var_os("OMOMO_SHARED_DATA").is_some() {
        panic!(
            "OMOMO_SHARED_DATA is set but the model bundle {} is missing",
            model_dir().display()
        );
    }
    eprintln!("skipping: no model bundle at {}", model_dir().display());
    false
}

/// A Stray Scanner odometry file: `seconds` at 30 Hz, swaying along x.
pub fn odometry_csv(seconds: u32) -> Vec<u8> {
    let mut csv = String::from("timestamp, frame, x, y, z, qx, qy, qz, qw\n");
    for i in 0..seconds * 30 {
        let t = 1000.0 + f64::from(i) / 30.0;
        let x = (f64::from(i) / 60.0).sin() * 0.5;
        csv.push_str(&format!("{t:.6},{i},{x:.6},1.0,0.0,1.0,0.0,0.0,0.0\n"));
    }
    csv.into_bytes()
}

/// A zip archive of `entries`, every one stored with `method`.
pub fn zip_of(entries: &[(&str, &[u8])], method: zip::CompressionMethod) -> Vec<u8> {
    use std::io::Write;
    let mut writer = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options = zip::write::SimpleFileOptions::default().compression_method(method);
    for (name, bytes) in entries {
        writer.start_file(*name, options).unwrap();
        writer.write_all(bytes).unwrap();
    }
    writer.finish().unwrap().into_inner()
}

/// The workspace's shipped model bundle.
pub fn model_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/default")
}

/// Whether the shipped model bundle is present (its config file exists).
pub fn model_present() -> bool {
    model_dir().join("config.json").exists()
}

/// A file under `shared/data`, or `None` (test skipped) when it is missing;
/// panics when `OMOMO_SHARED_DATA` is set, because CI must have the data.
pub fn shared_data(relative: &str) -> Option<Vec<u8>> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(relative);
    match std::fs::read(&path) {
        Ok(bytes) => Some(bytes),
        Err(e) => {
            if std::env::var_os("OMOMO_SHARED_DATA").is_some() {
                panic!(
                    "OMOMO_SHARED_DATA is set but {} is missing: {e}",
                    path.display()
                );
            }
            eprintln!("skipping: {} not found", path.display());
            None
        }
    }
}

/// An axis-aligned box OBJ, metres, y up (like an ARKit scan), centred on
/// the origin in x and z with its base at y = 0.
pub fn box_obj(width: f32, height: f32, depth: f32) -> String {
    let (x, z) = (width / 2.0, depth / 2.0);
    let mut obj = String::from("# generated box\n");
    for (vx, vy, vz) in [
        (-x, 0.0, -z),
        (x, 0.0, -z),
        (x, 0.0, z),
        (-x, 0.0, z),
        (-x, height, -z),
        (x, height, -z),
        (x, height, z),
        (-x, height, z),
    ] {
        obj.push_str(&format!("v {vx} {vy} {vz}\n"));
    }
    for [a, b, c] in [
        [1, 3, 2],
        [1, 4, 3],
        [5, 6, 7],
        [5, 7, 8],
        [1, 2, 6],
        [1, 6, 5],
        [2, 3, 7],
        [2, 7, 6],
        [3, 4, 8],
        [3, 8, 7],
        [4, 1, 5],
        [4, 5, 8],
    ] {
        obj.push_str(&format!("f {a} {b} {c}\n"));
    }
    obj
}

/// A server running in this process on 127.0.0.1 (random port) with the
/// real OMOMO runner and its own temporary data directory.
pub struct TestServer {
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    /// The data directory (deleted on drop).
    pub data: tempfile::TempDir,
    /// The configuration it runs with.
    pub config: ServerConfig,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<()>>,
}

/// A configuration for tests: loopback, fast heartbeats and retries.
pub fn test_config(data_dir: &Path, workers: usize) -> ServerConfig {
    let mut config = ServerConfig {
        addr: "127.0.0.1:0".parse().unwrap(),
        data_dir: data_dir.to_path_buf(),
        workers,
        model_dir: model_dir(),
        ..ServerConfig::default()
    };
    config.queue.heartbeat_interval_s = 1;
    config.queue.poll_interval_ms = 50;
    config.queue.retry_backoff_min_ms = 50;
    config.queue.retry_backoff_max_ms = 200;
    config
}

impl TestServer {
    /// Starts a server; `tweak` adjusts the test configuration first.
    pub async fn start(workers: usize, tweak: impl FnOnce(&mut ServerConfig)) -> Self {
        let data = tempfile::tempdir().unwrap();
        let mut config = test_config(data.path(), workers);
        tweak(&mut config);
        let runner = Arc::new(server::synthesis::OmomoRunner::new(&config.model_dir));
        let server = Server::start(config.clone(), runner).await.unwrap();
        let listener = tokio::net::TcpListener::bind(config.addr).await.unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(async move {
            server
                .serve(listener, async {
                    let _ = stopped.await;
                })
                .await
                .unwrap();
        });
        Self {
            base,
            data,
            config,
            stop: Some(stop),
            task: Some(task),
        }
    }

    /// Creates a token for `tenant` in this server's database.
    pub async fn token(&self, tenant: &str) -> String {
        let db = server::db::open(self.data.path()).await.unwrap();
        let name = format!("{tenant}-{}", server::db::new_ulid());
        let token = server::auth::create_token(&db, &name, tenant)
            .await
            .unwrap();
        db.close().await;
        token.token
    }

    /// Stops serving and waits for the shutdown to finish.
    pub async fn stop(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(task) = self.task.take() {
            let _ = task.await;
        }
    }
}

/// A client for one tenant of a server.
#[derive(Clone)]
pub struct Client {
    /// Base URL.
    pub base: String,
    /// Bearer token, if any.
    pub token: Option<String>,
    /// The HTTP client.
    pub http: reqwest::Client,
}

impl Client {
    /// A client sending `token`.
    pub fn new(base: &str, token: Option<String>) -> Self {
        Self {
            base: base.to_owned(),
            token,
            http: reqwest::Client::new(),
        }
    }

    /// A request builder with the token set.
    pub fn request(&self, method: reqwest::Method, path: &str) -> reqwest::RequestBuilder {
        let builder = self.http.request(method, format!("{}{path}", self.base));
        match &self.token {
            Some(t) => builder.bearer_auth(t),
            None => builder,
        }
    }

    /// `GET path` → (status, JSON body).
    pub async fn get_json(&self, path: &str) -> (u16, Value) {
        let r = self
            .request(reqwest::Method::GET, path)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// `POST path` with a JSON body → (status, JSON body).
    pub async fn post_json(&self, path: &str, body: &Value) -> (u16, Value) {
        let r = self
            .request(reqwest::Method::POST, path)
            .json(body)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// Uploads a capture → (status, JSON body).
    pub async fn upload(
        &self,
        pose_name: &str,
        pose: Vec<u8>,
        mesh_name: &str,
        mesh: Vec<u8>,
        options: Option<&str>,
    ) -> (u16, Value) {
        let mut form = Form::new()
            .part(
                "pose_log",
                Part::bytes(pose).file_name(pose_name.to_owned()),
            )
            .part("mesh", Part::bytes(mesh).file_name(mesh_name.to_owned()));
        if let Some(options) = options {
            form = form.part("options", Part::text(options.to_owned()));
        }
        let r = self
            .request(reqwest::Method::POST, "/v1/captures")
            .multipart(form)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// Polls `GET /v1/jobs/{id}` until `done(job)` or the timeout.
    pub async fn wait_job(
        &self,
        id: &str,
        timeout: Duration,
        done: impl Fn(&Value) -> bool,
    ) -> Value {
        let start = Instant::now();
        loop {
            let (status, job) = self.get_json(&format!("/v1/jobs/{id}")).await;
            assert_eq!(status, 200, "{job}");
            if done(&job) {
                return job;
            }
            assert!(
                start.elapsed() < timeout,
                "job {id} did not get there in {timeout:?}: {job}"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

/// The `omomo` binary as a child process.
pub struct Binary {
    /// The child.
    pub child: Child,
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    /// Kept open so that the child never writes to a closed pipe.
    _stdout: std::io::BufReader<std::process::ChildStdout>,
}

impl Binary {
    /// Starts `omomo serve` on a random port over `data_dir`, with test
    /// heartbeats, and waits until it prints its address.
    pub fn serve(data_dir: &Path, extra_env: &[(&str, &str)]) -> Self {
        let mut args: Vec<std::ffi::OsString> = vec!["--workers".into(), "1".into()];
        args.push("--data-dir".into());
        args.push(data_dir.into());
        Self::start("serve", &args, extra_env)
    }

    /// Starts `omomo SUBCOMMAND --addr 127.0.0.1:0 --model-dir … ARGS` with
    /// test heartbeats (`serve` or `worker`), and waits until it prints its
    /// address.
    pub fn start(
        subcommand: &str,
        args: &[std::ffi::OsString],
        extra_env: &[(&str, &str)],
    ) -> Self {
        use std::io::{BufRead, BufReader};
        let mut command = Command::new(env!("CARGO_BIN_EXE_omomo"));
        command
            .args([subcommand, "--addr", "127.0.0.1:0"])
            .args(args)
            .arg("--model-dir")
            .arg(model_dir())
            .env("OMOMO_QUEUE__HEARTBEAT_INTERVAL_S", "1")
            .env("OMOMO_QUEUE__POLL_INTERVAL_MS", "50")
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        for (k, v) in extra_env {
            command.env(k, v);
        }
        let mut child = command.spawn().expect("spawn omomo");
        let mut stdout = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        stdout.read_line(&mut line).unwrap();
        let base = line
            .trim()
            .strip_prefix("omomo listening on ")
            .or_else(|| {
                line.trim()
                    .strip_prefix("omomo worker on ")
                    .and_then(|rest| rest.split_whitespace().next())
            })
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .to_owned();
        Self {
            child,
            base,
            _stdout: stdout,
        }
    }

    /// The child's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGTERM, then waits for the graceful shutdown.
    pub fn terminate(mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let _ = self.child.wait();
    }

    /// `omomo token create` against `data_dir`.
    pub fn token(data_dir: &Path, name: &str, tenant: &str) -> String {
        let out = Command::new(env!("CARGO_BIN_EXE_omomo"))
            .args([
                "token",
                "create",
                "--name",
                name,
                "--tenant",
                tenant,
                "--data-dir",
            ])
            .arg(data_dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap().trim().to_owned()
    }

    /// `omomo token create` against the shared database `queue`.
    pub fn token_on_queue(queue: &str, name: &str, tenant: &str) -> String {
        let out = Command::new(env!("CARGO_BIN_EXE_omomo"))
            .args([
                "token", "create", "--name", name, "--tenant", tenant, "--queue", queue,
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap().trim().to_owned()
    }

    /// SIGKILL, no cleanup.
    pub fn kill9(mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }
}

impl Drop for Binary {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Flags of a scale-out node: `workers` job tasks, the shared queue and
/// store, and its own data directory.
pub fn node_args(workers: u32, queue: &str, storage: &str, data: &Path) -> Vec<std::ffi::OsString> {
    let mut args: Vec<std::ffi::OsString> = vec![
        "--workers".into(),
        workers.to_string().into(),
        "--queue".into(),
        queue.into(),
        "--storage".into(),
        storage.into(),
        "--data-dir".into(),
    ];
    args.push(data.into());
    args
}
