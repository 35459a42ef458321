//! [`AppState`] and [`Server`]: opening the data directory, wiring the
//! services, starting the job worker, serving, and shutting down in order.

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use tokio::net::TcpListener;
use tokio::sync::watch;
use tokio::task::JoinHandle;

use crate::auth::Authenticator;
use crate::captures::CaptureService;
use crate::config::{ConfigError, ServerConfig};
use crate::db::{self, Db, DbError};
use crate::jobs::executor::Executor;
use crate::jobs::live::{LiveJobs, StopReason};
use crate::jobs::queue;
use crate::jobs::runner::JobRunner;
use crate::jobs::service::JobService;
use crate::metrics::Metrics;
use crate::store::BlobStore;

/// Shared state of every handler: cheap to clone, all `Arc`s.
#[derive(Clone)]
pub struct AppState {
    /// The configuration the server started with.
    pub config: Arc<ServerConfig>,
    /// The database.
    pub db: Db,
    /// Uploads and outputs.
    pub store: BlobStore,
    /// Token checks.
    pub auth: Arc<Authenticator>,
    /// Capture operations.
    pub captures: Arc<CaptureService>,
    /// Job operations.
    pub jobs: Arc<JobService>,
    /// The model runner (for `/readyz`).
    pub runner: Arc<dyn JobRunner>,
    /// Counters.
    pub metrics: Arc<Metrics>,
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StartError {
    /// The configuration is not acceptable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The data directory could not be created.
    #[error("data directory {path}: {source}")]
    DataDir {
        /// The directory.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The database could not be opened.
    #[error(transparent)]
    Db(#[from] DbError),
    /// The object store could not be opened.
    #[error("object store: {0}")]
    Store(#[from] object_store::Error),
    /// Serving failed.
    #[error("serving: {0}")]
    Serve(#[source] std::io::Error),
}

/// A started server: services wired, worker running.
pub struct Server {
    state: AppState,
    live: Arc<LiveJobs>,
    shutdown: watch::Sender<bool>,
    worker: Option<JoinHandle<()>>,
}

impl Server {
    /// Opens (or creates) the data directory and starts the job worker.
    pub async fn start(
        config: ServerConfig,
        runner: Arc<dyn JobRunner>,
    ) -> Result<Self, StartError> {
        config.validate()?;
        std::fs::create_dir_all(&config.data_dir).map_err(|source| StartError::DataDir {
            path: config.data_dir.clone(),
            source,
        })?;
        let pool = db::connect(&config.data_dir, config.database_url.as_deref()).await?;
        let store = BlobStore::open(&config.data_dir, config.storage_url.as_deref())?;
        tracing::info!(
            database = pool.backend(),
            storage = config.storage_url.as_deref().unwrap_or("data directory"),
            workers = config.workers,
            "data stores open"
        );
        let live = Arc::new(LiveJobs::default());
        let metrics = Arc::new(Metrics::default());
        let config = Arc::new(config);
        let jobs = Arc::new(JobService::new(
            pool.clone(),
            live.clone(),
            runner.clone(),
            config.limits.clone(),
            config.queue.clone(),
        ));
        let state = AppState {
            auth: Arc::new(Authenticator::new(pool.clone(), config.dev)),
            captures: Arc::new(CaptureService::new(
                pool.clone(),
                store.clone(),
                config.limits.clone(),
            )),
            jobs,
            runner: runner.clone(),
            metrics: metrics.clone(),
            db: pool.clone(),
            store: store.clone(),
            config: config.clone(),
        };
        let (shutdown, shutdown_rx) = watch::channel(false);
        let worker = (config.workers > 0).then(|| {
            let executor = Arc::new(Executor {
                db: pool.clone(),
                owner: format!("run-{}-{}", std::process::id(), db::new_ulid()),
                store,
                live: live.clone(),
                runner,
                metrics,
                queue: config.queue.clone(),
                limits: config.limits.clone(),
            });
            queue::spawn_worker(
                pool,
                executor,
                config.queue.clone(),
                config.workers,
                shutdown_rx,
            )
        });
        Ok(Self {
            state,
            live,
            shutdown,
            worker,
        })
    }

    /// The handlers' state.
    pub fn state(&self) -> AppState {
        self.state.clone()
    }

    /// Serves on `listener` until `signal` completes, then shuts down:
    /// stops taking requests, stops running jobs (they go back to the
    /// queue) and waits for the worker to hand its tasks back.
    pub async fn serve(
        self,
        listener: TcpListener,
        signal: impl Future<Output = ()> + Send + 'static,
    ) -> Result<(), StartError> {
        let router = crate::routes::app(self.state());
        let served = axum::serve(listener, router)
            .with_graceful_shutdown(signal)
            .await;
        self.shutdown().await;
        served.map_err(StartError::Serve)
    }

    /// Like [`Self::serve`], with only the operational routes (a worker
    /// node: `omomo worker`).
    pub async fn serve_ops(
        self,
        listener: TcpListener,
        signal: impl Future<Output = ()> + Send + 'static,
    ) -> Result<(), StartError> {
        let router = crate::routes::ops_app(self.state());
        let served = axum::serve(listener, router)
            .with_graceful_shutdown(signal)
            .await;
        self.shutdown().await;
        served.map_err(StartError::Serve)
    }

    /// Stops the worker; running jobs are interrupted and re-queued.
    pub async fn shutdown(mut self) {
        let _ = self.shutdown.send(true);
        // Let the worker observe the signal before runs start failing, so
        // no interrupted run is mistaken for one to retry now.
        tokio::time::sleep(Duration::from_millis(50)).await;
        let interrupted = self.live.stop_all(StopReason::Shutdown);
        if interrupted > 0 {
            tracing::info!(interrupted, "shutdown: running jobs go back to the queue");
        }
        if let Some(worker) = self.worker.take()
            && tokio::time::timeout(Duration::from_secs(30), worker)
                .await
                .is_err()
        {
            tracing::warn!("shutdown: the job worker did not stop within 30 s");
        }
        self.state.db.close().await;
    }
}
