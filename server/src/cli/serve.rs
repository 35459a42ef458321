//! `omomo serve [--addr 127.0.0.1:8080] [--data-dir ./omomo-data] [--dev]
//! [--workers N] [--queue postgres://…] [--storage s3://BUCKET/PREFIX]
//! [--config omomo.toml] [--model-dir DIR]`: the capture server.
//! Configuration layers, later winning: built-in defaults, the TOML file,
//! `OMOMO_*` variables, flags.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use server::synthesis::OmomoRunner;
use server::{Server, ServerConfig};

/// Flags of `omomo serve`.
#[derive(clap::Args)]
pub struct Args {
    /// Address to listen on (port 0 picks a free port).
    #[arg(long)]
    addr: Option<SocketAddr>,
    /// Allow requests without a token (loopback addresses only).
    #[arg(long)]
    dev: bool,
    /// The web app's directory (default: `web/` of this checkout).
    #[arg(long)]
    web_dir: Option<PathBuf>,
    #[command(flatten)]
    common: NodeArgs,
}

/// Flags that `omomo serve` and `omomo worker` share.
#[derive(clap::Args)]
pub struct NodeArgs {
    /// Directory of the embedded database and stored files (created if
    /// missing).
    #[arg(long)]
    data_dir: Option<PathBuf>,
    /// Jobs run at the same time by this process (`serve --workers 0`: an
    /// API node that accepts jobs and runs none).
    #[arg(long)]
    workers: Option<usize>,
    /// The shared database and job queue, `postgres://USER:PASSWORD@HOST/DB`
    /// (default: the SQLite file in the data directory). Also
    /// `OMOMO_DATABASE_URL`.
    #[arg(long, value_name = "URL")]
    queue: Option<String>,
    /// Where uploads and outputs are stored, `s3://BUCKET/PREFIX` (AWS_*
    /// variables give credentials and endpoint) or `file:///DIR` (default:
    /// the data directory). Also `OMOMO_STORAGE_URL`.
    #[arg(long, value_name = "URL")]
    storage: Option<String>,
    /// TOML configuration file (keys as in `ServerConfig`).
    #[arg(long, env = "OMOMO_CONFIG")]
    config: Option<PathBuf>,
    /// Model bundle served as model `default`.
    #[arg(long)]
    model_dir: Option<PathBuf>,
}

/// The configuration from the layers (defaults, file, environment) and the
/// shared flags.
pub fn node_config(args: NodeArgs) -> anyhow::Result<ServerConfig> {
    let file = match &args.config {
        Some(path) => Some((
            path.clone(),
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?,
        )),
        None => None,
    };
    let mut config = ServerConfig::from_layers(file, std::env::vars())?;
    if let Some(dir) = args.data_dir {
        config.data_dir = dir;
    }
    if let Some(workers) = args.workers {
        config.workers = workers;
    }
    if let Some(url) = args.queue {
        config.database_url = Some(url);
    }
    if let Some(url) = args.storage {
        config.storage_url = Some(url);
    }
    match args.model_dir {
        Some(dir) => config.model_dir = dir,
        None if config.model_dir == ServerConfig::default().model_dir => {
            config.model_dir = super::default_model_dir(&config.model_dir);
        }
        None => {}
    }
    Ok(config)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut config = node_config(args.common)?;
    if let Some(addr) = args.addr {
        config.addr = addr;
    }
    config.dev |= args.dev;
    if let Some(dir) = args.web_dir {
        config.web_dir = Some(dir);
    }
    if config.web_dir.is_none() {
        config.web_dir = Some(server::web::default_web_dir());
    }
    config.validate()?;
    if config.dev {
        tracing::warn!(
            "DEVELOPMENT MODE: requests WITHOUT A TOKEN are accepted as tenant 'dev' on {}. \
             Never use --dev on a shared machine.",
            config.addr
        );
    }
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async move {
        let runner = Arc::new(OmomoRunner::new(&config.model_dir));
        let listener = tokio::net::TcpListener::bind(config.addr)
            .await
            .with_context(|| format!("binding {}", config.addr))?;
        let addr = listener.local_addr()?;
        let server = Server::start(config, runner).await?;
        // Tests and scripts read this line to find the port.
        println!("omomo listening on http://{addr}");
        tracing::info!(%addr, "serving");
        server.serve(listener, shutdown_signal()).await?;
        anyhow::Ok(())
    })
}

/// Completes on Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {}
        _ = terminate => {}
    }
    tracing::info!("shutdown requested");
}
