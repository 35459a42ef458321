//! Real backing services for the scale-out tests, started by the test
//! itself so that it can restart them: a PostgreSQL server from the
//! machine's binaries (`.ci/run` installs Debian's `postgresql`) and an
//! S3-compatible server (`moto_server`, from PyPI's `moto[server]`, which
//! `.ci/run` installs). When one is missing the test is skipped, or fails
//! when `OMOMO_SHARED_DATA` is set (CI).

use std::net::TcpListener;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A port that was free a moment ago.
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn missing(what: &str) -> Option<std::convert::Infallible> {
    if std::env::var_os("OMOMO_SHARED_DATA").is_some() {
        panic!("OMOMO_SHARED_DATA is set but {what}");
    }
    eprintln!("skipping: {what}");
    None
}

fn wait_for_port(port: u16, within: Duration) {
    let start = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            start.elapsed() < within,
            "nothing listens on port {port} after {within:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A PostgreSQL server on 127.0.0.1 with its own data directory.
pub struct Postgres {
    bin: PathBuf,
    dir: tempfile::TempDir,
    /// The port it listens on.
    pub port: u16,
    child: Option<Child>,
    as_user: Option<&'static str>,
}

impl Postgres {
    /// `initdb` and start, or `None` when no PostgreSQL is installed.
    pub fn start() -> Option<Self> {
        let bin = find_pg_bin()?;
        let dir = tempfile::tempdir().unwrap();
        // PostgreSQL refuses to run as root: run it as `postgres` then.
        let as_user = is_root().then_some("postgres");
        if let Some(user) = as_user {
            let status = Command::new("chown")
                .args(["-R", user])
                .arg(dir.path())
                .status()
                .unwrap();
            assert!(status.success());
        }
        let mut pg = Self {
            bin,
            dir,
            port: free_port(),
            child: None,
            as_user,
        };
        let out = pg
            .command("initdb")
            .args([
                "-U",
                "omomo",
                "-A",
                "trust",
                "-E",
                "UTF8",
                "--locale=C",
                "-D",
            ])
            .arg(pg.data())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "initdb: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        pg.run();
        Some(pg)
    }

    /// `postgres://omomo@127.0.0.1:PORT/postgres`.
    pub fn url(&self) -> String {
        format!("postgres://omomo@127.0.0.1:{}/postgres", self.port)
    }

    fn data(&self) -> PathBuf {
        self.dir.path().join("data")
    }

    fn command(&self, program: &str) -> Command {
        let path = self.bin.join(program);
        match self.as_user {
            Some(user) => {
                let mut c = Command::new("runuser");
                c.args(["-u", user, "--"]).arg(path);
                c
            }
            None => Command::new(path),
        }
    }

    fn run(&mut self) {
        let child = self
            .command("postgres")
            .arg("-D")
            .arg(self.data())
            .args(["-p", &self.port.to_string()])
            .args(["-c", "listen_addresses=127.0.0.1"])
            .arg("-c")
            .arg(format!(
                "unix_socket_directories={}",
                self.dir.path().display()
            ))
            .args(["-c", "fsync=off", "-c", "max_connections=200"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        self.child = Some(child);
        wait_for_port(self.port, Duration::from_secs(30));
        // Accepting TCP is not yet accepting queries; give recovery a moment.
        let start = Instant::now();
        while !self.ready() {
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "postgres not ready"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn ready(&self) -> bool {
        self.command("pg_isready")
            .args(["-h", "127.0.0.1", "-p", &self.port.to_string()])
            .stdout(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    }

    /// Stops the server (fast shutdown: open connections are closed) and
    /// starts it again on the same port and data.
    pub fn restart(&mut self) {
        self.stop();
        self.run();
    }

    fn stop(&mut self) {
        let out = self
            .command("pg_ctl")
            .args(["stop", "-m", "fast", "-w", "-D"])
            .arg(self.data())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "pg_ctl stop: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        if let Some(mut child) = self.child.take() {
            let _ = child.wait();
        }
    }
}

impl Drop for Postgres {
    fn drop(&mut self) {
        if self.child.is_some() {
            let _ = self
                .command("pg_ctl")
                .args(["stop", "-m", "immediate", "-D"])
                .arg(self.data())
                .output();
            if let Some(mut child) = self.child.take() {
                let _ = child.kill();
                let _ = child.wait();
            }
        }
    }
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

fn find_pg_bin() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("OMOMO_TEST_PG_BIN") {
        return Some(PathBuf::from(dir));
    }
    let mut versions: Vec<PathBuf> = std::fs::read_dir("/usr/lib/postgresql")
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path().join("bin"))
        .filter(|bin| bin.join("postgres").exists() && bin.join("initdb").exists())
        .collect();
    versions.sort();
    match versions.pop() {
        Some(bin) => Some(bin),
        None => {
            missing("no PostgreSQL server binaries (apt install postgresql)")?;
            None
        }
    }
}

/// An S3-compatible server (moto) on 127.0.0.1 with one bucket.
pub struct S3 {
    child: Child,
    /// `http://127.0.0.1:PORT`.
    pub endpoint: String,
    /// The bucket made at start.
    pub bucket: String,
}

impl S3 {
    /// Starts `moto_server` and creates `bucket`, or `None` when moto is
    /// not installed (`OMOMO_TEST_MOTO` names the program, else PATH).
    pub fn start(bucket: &str) -> Option<Self> {
        let program = std::env::var_os("OMOMO_TEST_MOTO")
            .map(PathBuf::from)
            .or_else(|| which("moto_server"));
        let Some(program) = program else {
            missing("no moto_server (pip install 'moto[server]') for the S3 tests")?;
            return None;
        };
        let port = free_port();
        let child = Command::new(program)
            .args(["-H", "127.0.0.1", "-p", &port.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        wait_for_port(port, Duration::from_secs(60));
        let endpoint = format!("http://127.0.0.1:{port}");
        // moto accepts unsigned requests: create the bucket with a bare PUT.
        let status = std::process::Command::new("python3")
            .arg("-c")
            .arg(format!(
                "import urllib.request as u; u.urlopen(u.Request('{endpoint}/{bucket}', method='PUT')).read()"
            ))
            .status()
            .unwrap();
        assert!(status.success(), "creating bucket {bucket}");
        Some(Self {
            child,
            endpoint,
            bucket: bucket.to_owned(),
        })
    }

    /// The `AWS_*` variables that point `object_store` at this server.
    pub fn env(&self) -> Vec<(&'static str, String)> {
        vec![
            ("AWS_ACCESS_KEY_ID", "test".into()),
            ("AWS_SECRET_ACCESS_KEY", "test".into()),
            ("AWS_REGION", "us-east-1".into()),
            ("AWS_ENDPOINT", self.endpoint.clone()),
            ("AWS_ALLOW_HTTP", "true".into()),
            ("AWS_VIRTUAL_HOSTED_STYLE_REQUEST", "false".into()),
        ]
    }
}

impl Drop for S3 {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn which(program: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|dir| dir.join(program))
            .find(|p| p.is_file())
    })
}
