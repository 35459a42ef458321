//! `omomo token create --name NAME [--tenant TENANT] [--data-dir DIR]
//! [--queue postgres://…]`: creates an API token and prints it once (only
//! its SHA-256 is stored).

use std::path::PathBuf;

use anyhow::Context;

/// Flags of `omomo token`.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: TokenCommand,
}

#[derive(clap::Subcommand)]
enum TokenCommand {
    /// Create a token; it is printed once and cannot be shown again.
    Create {
        /// A unique name for the token (who or what uses it).
        #[arg(long)]
        name: String,
        /// The tenant it acts for (default: the name). Tokens of one tenant
        /// see the same captures and jobs.
        #[arg(long)]
        tenant: Option<String>,
        /// The server's data directory.
        #[arg(long, env = "OMOMO_DATA_DIR", default_value = "omomo-data")]
        data_dir: PathBuf,
        /// The shared PostgreSQL database, as given to `serve --queue`
        /// (default: the SQLite file in the data directory).
        #[arg(long, env = "OMOMO_DATABASE_URL", value_name = "URL")]
        queue: Option<String>,
    },
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let TokenCommand::Create {
        name,
        tenant,
        data_dir,
        queue,
    } = args.command;
    let tenant = tenant.unwrap_or_else(|| name.clone());
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let token = runtime.block_on(async {
        if queue.is_none() {
            std::fs::create_dir_all(&data_dir)
                .with_context(|| format!("creating {}", data_dir.display()))?;
        }
        let db = server::db::connect(&data_dir, queue.as_deref()).await?;
        let token = server::auth::create_token(&db, &name, &tenant).await?;
        db.close().await;
        anyhow::Ok(token)
    })?;
    eprintln!(
        "created token {} ({name}) for tenant {tenant}; it is shown only now:",
        token.id
    );
    println!("{}", token.token);
    Ok(())
}
