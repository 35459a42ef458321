//! Server configuration: one plain struct per concern, each `Default` being
//! the value the server ships with.
//!
//! Only the binary turns files, flags and environment variables into a
//! [`ServerConfig`]; this module offers [`ServerConfig::from_layers`] so that
//! the merge rules (defaults < TOML file < `OMOMO_*` variables) are written
//! once and tested, but it never reads the environment itself.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use serde::{Deserialize, Serialize};

/// Everything `omomo serve` needs to run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// Address to listen on.
    pub addr: SocketAddr,
    /// Directory holding the SQLite database (`omomo.db`) and the object
    /// store (`objects/`); created on first start.
    pub data_dir: PathBuf,
    /// Development mode: requests without a token act as tenant `dev`.
    /// Refused unless `addr` is a loopback address.
    pub dev: bool,
    /// Number of jobs run at the same time by this process; `0` makes an
    /// API-only node that accepts jobs but runs none.
    pub workers: usize,
    /// Directory of the model bundle served as model `default`.
    pub model_dir: PathBuf,
    /// The database of tenants, tokens, jobs and the queue:
    /// `postgres://USER:PASSWORD@HOST:PORT/DATABASE` for a server shared by
    /// several API and worker processes; `None` for the embedded SQLite file
    /// `omomo.db` in `data_dir`.
    pub database_url: Option<String>,
    /// Where uploads and outputs are stored: `s3://BUCKET/PREFIX` (S3 or
    /// any S3-compatible store; credentials and endpoint from the `AWS_*`
    /// variables), `file:///DIR`, or `None` for `objects/` in `data_dir`.
    pub storage_url: Option<String>,
    /// The web app's directory (`web/`, holding `app/index.html`), served
    /// at `/`; `None` serves the API only.
    pub web_dir: Option<PathBuf>,
    /// Size, duration and rate caps.
    pub limits: LimitsConfig,
    /// Job queue behaviour.
    pub queue: QueueConfig,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            addr: SocketAddr::from(([127, 0, 0, 1], 8080)),
            data_dir: PathBuf::from("omomo-data"),
            dev: false,
            workers: 1,
            model_dir: PathBuf::from("models/default"),
            database_url: None,
            storage_url: None,
            web_dir: None,
            limits: LimitsConfig::default(),
            queue: QueueConfig::default(),
        }
    }
}

/// Caps on what a client may send or ask for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LimitsConfig {
    /// Largest `POST /v1/captures` request body, bytes.
    pub max_upload_bytes: u64,
    /// Largest mesh part, bytes.
    pub max_mesh_bytes: u64,
    /// Most vertices a mesh may have after loading.
    pub max_mesh_vertices: usize,
    /// Longest capture accepted, seconds of object motion.
    pub max_capture_duration_s: f64,
    /// Most entries a zip upload may hold.
    pub zip_max_entries: usize,
    /// Largest uncompressed zip entry, bytes.
    pub zip_max_entry_bytes: u64,
    /// Largest total uncompressed size of a zip, bytes.
    pub zip_max_total_bytes: u64,
    /// Largest uncompressed/compressed ratio of a zip entry (zip bombs).
    pub zip_max_ratio: u64,
    /// Most jobs one tenant may have queued at once (beyond: 429).
    pub max_queued_jobs_per_tenant: u32,
    /// Most samples one job may ask for.
    pub max_samples: u32,
    /// Most DDIM steps one job may ask for.
    pub max_steps: u32,
    /// Time limit for producing a response, seconds (uploads excepted).
    pub request_timeout_s: u64,
    /// Time limit for an upload request, seconds.
    pub upload_timeout_s: u64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self {
            max_upload_bytes: 512 << 20,
            max_mesh_bytes: 64 << 20,
            max_mesh_vertices: 1_000_000,
            max_capture_duration_s: 600.0,
            zip_max_entries: 100_000,
            zip_max_entry_bytes: 256 << 20,
            zip_max_total_bytes: 1 << 30,
            zip_max_ratio: 200,
            max_queued_jobs_per_tenant: 16,
            max_samples: 8,
            max_steps: 1000,
            request_timeout_s: 30,
            upload_timeout_s: 300,
        }
    }
}

impl LimitsConfig {
    /// [`Self::request_timeout_s`] as a duration.
    pub fn request_timeout(&self) -> Duration {
        Duration::from_secs(self.request_timeout_s)
    }

    /// [`Self::upload_timeout_s`] as a duration.
    pub fn upload_timeout(&self) -> Duration {
        Duration::from_secs(self.upload_timeout_s)
    }
}

/// How the durable job queue runs jobs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QueueConfig {
    /// Worker heartbeat period, seconds. A worker that misses two
    /// heartbeats loses its lease and its jobs are run again; after a crash
    /// the restarted process waits one period before it takes its lease back.
    pub heartbeat_interval_s: u64,
    /// How often an idle worker looks for new jobs, milliseconds.
    pub poll_interval_ms: u64,
    /// Wall-clock limit of one job run, seconds; beyond it the job fails
    /// with `job_timeout` and is not retried.
    pub job_timeout_s: u64,
    /// Retries after a transient failure (storage I/O, an unavailable model).
    pub retries: usize,
    /// First retry delay, milliseconds; doubles per retry.
    pub retry_backoff_min_ms: u64,
    /// Longest retry delay, milliseconds.
    pub retry_backoff_max_ms: u64,
    /// How many times a job may be started again after its worker died
    /// (crash, kill -9) before it fails with `worker_lost`.
    pub max_restarts: u32,
    /// `Retry-After` sent with a 429 for a full per-tenant queue, seconds.
    pub retry_after_s: u64,
}

impl Default for QueueConfig {
    fn default() -> Self {
        Self {
            heartbeat_interval_s: 5,
            poll_interval_ms: 200,
            job_timeout_s: 3600,
            retries: 3,
            retry_backoff_min_ms: 1000,
            retry_backoff_max_ms: 60_000,
            max_restarts: 5,
            retry_after_s: 30,
        }
    }
}

/// Why a configuration could not be built or accepted.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The TOML file does not parse or has unknown or mistyped keys.
    #[error("config file {path}: {message}")]
    File {
        /// The file as given.
        path: PathBuf,
        /// The TOML parser's message (it names the line and key).
        message: String,
    },
    /// An `OMOMO_*` variable names a known key but its value has the wrong type.
    #[error("environment variable {var}: {message}")]
    Env {
        /// The variable name.
        var: String,
        /// What was wrong with it.
        message: String,
    },
    /// `dev` was set with a non-loopback listen address.
    #[error("--dev allows unauthenticated access and only binds to loopback addresses, not {addr}")]
    DevNotLoopback {
        /// The refused address.
        addr: SocketAddr,
    },
    /// A value is out of its allowed range.
    #[error("config key {key}: {message}")]
    Invalid {
        /// Dotted key, e.g. `queue.heartbeat_interval_s`.
        key: &'static str,
        /// What is allowed.
        message: &'static str,
    },
}

impl ServerConfig {
    /// Builds a config from its layers, later layers winning: the defaults,
    /// then the TOML text of a config file (`file`: its path and contents),
    /// then environment variables given as `(name, value)` pairs.
    ///
    /// A variable is used only when it names an existing key:
    /// `OMOMO_WORKERS` sets `workers`, `OMOMO_LIMITS__MAX_UPLOAD_BYTES` sets
    /// `limits.max_upload_bytes` (sections joined by a double underscore).
    /// Other `OMOMO_*` variables (such as `OMOMO_SHARED_DATA`) are ignored.
    pub fn from_layers(
        file: Option<(PathBuf, String)>,
        env: impl IntoIterator<Item = (String, String)>,
    ) -> Result<Self, ConfigError> {
        // The defaults are ASCII paths, an address and numbers, which always
        // serialise; the error arm exists only to avoid a panic path.
        let mut table =
            toml::Table::try_from(ServerConfig::default()).map_err(|_| ConfigError::Invalid {
                key: "(defaults)",
                message: "the built-in defaults do not serialise to TOML",
            })?;
        if let Some((path, text)) = file {
            let from_file: toml::Table =
                text.parse()
                    .map_err(|e: toml::de::Error| ConfigError::File {
                        path: path.clone(),
                        message: e.to_string(),
                    })?;
            merge(&mut table, from_file);
            // Re-check the file alone against the schema so that an unknown
            // key in it is reported with the file's name.
            toml::Value::Table(table.clone())
                .try_into::<ServerConfig>()
                .map_err(|e| ConfigError::File {
                    path,
                    message: e.to_string(),
                })?;
        }
        for (var, value) in env {
            let Some(rest) = var.strip_prefix("OMOMO_") else {
                continue;
            };
            let path: Vec<String> = rest.split("__").map(|p| p.to_ascii_lowercase()).collect();
            if let Some(slot) = lookup_mut(&mut table, &path) {
                *slot = parse_like(slot, &value).ok_or_else(|| ConfigError::Env {
                    var: var.clone(),
                    message: format!("expected a value like {slot}, got {value:?}"),
                })?;
            } else if let [key] = path.as_slice()
                && OPTIONAL_TEXT_KEYS.contains(&key.as_str())
            {
                // Unset optional keys are absent from the defaults' table.
                table.insert(key.clone(), toml::Value::String(value));
            }
        }
        let config: ServerConfig =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| ConfigError::Env {
                    var: "OMOMO_*".into(),
                    message: e.to_string(),
                })?;
        config.validate()?;
        Ok(config)
    }

    /// Checks the cross-field rules (dev only on loopback, non-zero periods).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.dev && !self.addr.ip().is_loopback() {
            return Err(ConfigError::DevNotLoopback { addr: self.addr });
        }
        if self.queue.heartbeat_interval_s == 0 {
            return Err(ConfigError::Invalid {
                key: "queue.heartbeat_interval_s",
                message: "must be at least 1",
            });
        }
        if self.queue.poll_interval_ms == 0 {
            return Err(ConfigError::Invalid {
                key: "queue.poll_interval_ms",
                message: "must be at least 1",
            });
        }
        if self.limits.max_samples == 0 {
            return Err(ConfigError::Invalid {
                key: "limits.max_samples",
                message: "must be at least 1",
            });
        }
        Ok(())
    }
}

/// Top-level keys whose default is `None` and whose value is text, settable
/// from `OMOMO_<KEY>`.
const OPTIONAL_TEXT_KEYS: &[&str] = &["database_url", "storage_url", "web_dir"];

fn merge(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

fn lookup_mut<'a>(table: &'a mut toml::Table, path: &[String]) -> Option<&'a mut toml::Value> {
    let (first, rest) = path.split_first()?;
    let value = table.get_mut(first)?;
    if rest.is_empty() {
        return (!value.is_table()).then_some(value);
    }
    match value {
        toml::Value::Table(t) => lookup_mut(t, rest),
        _ => None,
    }
}

/// Parses `text` as a value of the same TOML type as `like`.
fn parse_like(like: &toml::Value, text: &str) -> Option<toml::Value> {
    Some(match like {
        toml::Value::String(_) => toml::Value::String(text.to_owned()),
        toml::Value::Integer(_) => toml::Value::Integer(text.trim().parse().ok()?),
        toml::Value::Float(_) => toml::Value::Float(text.trim().parse().ok()?),
        toml::Value::Boolean(_) => toml::Value::Boolean(match text.trim() {
            "1" | "true" | "yes" | "on" => true,
            "0" | "false" | "no" | "off" | "" => false,
            _ => return None,
        }),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    #[test]
    fn layers_apply_in_order_file_then_env() {
        let file = (
            PathBuf::from("omomo.toml"),
            "workers = 3\n[limits]\nmax_samples = 4\nmax_upload_bytes = 1000\n".to_string(),
        );
        let cfg = ServerConfig::from_layers(
            Some(file),
            env(&[
                ("OMOMO_LIMITS__MAX_UPLOAD_BYTES", "2000"),
                ("OMOMO_DEV", "true"),
                ("OMOMO_SHARED_DATA", "1"),
                ("PATH", "/bin"),
            ]),
        )
        .unwrap();
        assert_eq!(cfg.workers, 3);
        assert_eq!(cfg.limits.max_samples, 4);
        assert_eq!(cfg.limits.max_upload_bytes, 2000);
        assert!(cfg.dev);
        assert_eq!(cfg.queue, QueueConfig::default());
    }

    #[test]
    fn unknown_file_key_is_an_error_naming_the_file() {
        let file = (PathBuf::from("x.toml"), "wokers = 3\n".to_string());
        let err = ServerConfig::from_layers(Some(file), Vec::new()).unwrap_err();
        assert!(matches!(err, ConfigError::File { .. }), "{err}");
        assert!(err.to_string().contains("x.toml"), "{err}");
        assert!(err.to_string().contains("wokers"), "{err}");
    }

    #[test]
    fn optional_keys_are_set_from_the_environment() {
        let config = ServerConfig::from_layers(
            None,
            env(&[
                ("OMOMO_DATABASE_URL", "postgres://db/omomo"),
                ("OMOMO_STORAGE_URL", "s3://bucket/prefix"),
                ("OMOMO_WEB_DIR", "/opt/omomo/web"),
            ]),
        )
        .unwrap();
        assert_eq!(config.database_url.as_deref(), Some("postgres://db/omomo"));
        assert_eq!(config.storage_url.as_deref(), Some("s3://bucket/prefix"));
        assert_eq!(config.web_dir, Some(PathBuf::from("/opt/omomo/web")));
        assert_eq!(ServerConfig::default().database_url, None);
    }

    #[test]
    fn mistyped_env_value_is_an_error() {
        let err = ServerConfig::from_layers(None, env(&[("OMOMO_WORKERS", "many")])).unwrap_err();
        assert!(matches!(err, ConfigError::Env { ref var, .. } if var == "OMOMO_WORKERS"));
    }

    #[test]
    fn dev_mode_refuses_a_public_address() {
        let err = ServerConfig::from_layers(
            None,
            env(&[("OMOMO_DEV", "1"), ("OMOMO_ADDR", "0.0.0.0:8080")]),
        )
        .unwrap_err();
        assert!(matches!(err, ConfigError::DevNotLoopback { .. }));
        let ok = ServerConfig::from_layers(
            None,
            env(&[("OMOMO_DEV", "1"), ("OMOMO_ADDR", "[::1]:9000")]),
        )
        .unwrap();
        assert!(ok.dev);
    }
}
