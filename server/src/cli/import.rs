//! `omomo import --stage1 model.pt --stage2 model.pt --stats stats.json
//! [--bps bps.pt] -o BUNDLE`: converts the official OMOMO release
//! checkpoints into a model bundle that `omomo synth --model BUNDLE` and the
//! server read.

use std::path::PathBuf;

use anyhow::Context;
use burn::prelude::Device;
use omomo::import::{ImportPaths, import_bundle};

/// Flags of `omomo import`.
#[derive(clap::Args)]
pub struct Args {
    /// Stage-1 trainer checkpoint (`pretrained_models/stage1/model.pt`).
    #[arg(long)]
    pub stage1: PathBuf,
    /// Stage-2 trainer checkpoint (`pretrained_models/stage2/model.pt`).
    #[arg(long)]
    pub stage2: PathBuf,
    /// Normalisation statistics converted by `tools/torch_reference/convert_stats.py`.
    #[arg(long)]
    pub stats: PathBuf,
    /// The release's `bps.pt`; without it the seed-13 reference basis is used.
    #[arg(long)]
    pub bps: Option<PathBuf>,
    /// Output bundle folder.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Model id written into the bundle.
    #[arg(long, default_value = "omomo-official")]
    pub id: String,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let paths = ImportPaths {
        stage1: args.stage1,
        stage2: args.stage2,
        stats: args.stats,
        bps: args.bps,
    };
    let device = Device::flex();
    let report = import_bundle(&paths, &args.id, &args.out, &device)
        .with_context(|| format!("importing into {}", args.out.display()))?;
    for (name, stage) in [("stage 1", &report.stage1), ("stage 2", &report.stage2)] {
        println!(
            "{name}: {} parameters from `{}`; checked {}; skipped {}",
            stage.applied,
            stage.prefix,
            stage.checked.join(", "),
            if stage.ignored.is_empty() {
                "nothing".to_string()
            } else {
                stage.ignored.join(", ")
            }
        );
    }
    if !report.reference_basis {
        println!(
            "note: the BPS basis differs from the seed-13 reference basis; the bundle keeps the given one"
        );
    }
    println!("wrote bundle {} (id {})", args.out.display(), args.id);
    Ok(())
}
