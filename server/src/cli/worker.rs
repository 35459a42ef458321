//! `omomo worker --queue postgres://… [--storage s3://BUCKET/PREFIX]
//! [--workers N] [--addr 127.0.0.1:8081]`: a worker-only node. It runs jobs
//! from the shared queue and serves only `/healthz`, `/readyz` and
//! `/metrics`; API nodes (`omomo serve --workers 0`) take the requests.

use std::net::SocketAddr;
use std::sync::Arc;

use anyhow::Context;
use server::Server;
use server::synthesis::OmomoRunner;

use super::serve::{NodeArgs, node_config, shutdown_signal};

/// Flags of `omomo worker`.
#[derive(clap::Args)]
pub struct Args {
    /// Address of the health and metrics endpoints (port 0 picks a free
    /// port).
    #[arg(long, default_value = "127.0.0.1:8081")]
    addr: SocketAddr,
    #[command(flatten)]
    common: NodeArgs,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut config = node_config(args.common)?;
    config.addr = args.addr;
    config.dev = false;
    config.web_dir = None;
    if config.workers == 0 {
        anyhow::bail!("a worker node needs --workers 1 or more");
    }
    if config.database_url.is_none() {
        tracing::warn!(
            "no --queue given: this worker uses the SQLite database in {}; \
             several processes need a shared PostgreSQL queue",
            config.data_dir.display()
        );
    }
    config.validate()?;
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async move {
        let runner = Arc::new(OmomoRunner::new(&config.model_dir));
        let listener = tokio::net::TcpListener::bind(config.addr)
            .await
            .with_context(|| format!("binding {}", config.addr))?;
        let addr = listener.local_addr()?;
        let workers = config.workers;
        let server = Server::start(config, runner).await?;
        // Tests and scripts read this line to find the port.
        println!("omomo worker on http://{addr} ({workers} job tasks)");
        server.serve_ops(listener, shutdown_signal()).await?;
        anyhow::Ok(())
    })
}
