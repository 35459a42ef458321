//! `omomo inspect PATH [--mesh MESH] [--offset OFFSET.json] [--json]`.

use std::path::PathBuf;

/// Flags of `omomo inspect`.
#[derive(clap::Args)]
pub struct Args {
    /// Pose log: a file, an export folder or a zip.
    pub path: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::bail!("inspect is not wired yet: {}", args.path.display())
}
