//! `omomo data --mocap DIR --sequences N --seed S --out DIR`: generates the
//! procedural human–object interaction dataset (train, validation, test and
//! unseen-object splits) that `omomo train` and `omomo eval` read.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use omomo::data::generate::GeneratorConfig;
use omomo::data::store::save_dataset;
use omomo::data::{Generator, Split, SplitConfig};

/// Flags of `omomo data`.
#[derive(clap::Args)]
pub struct Args {
    /// Folder of the mocap clips the gaits come from (e.g. ../shared/data/mocap).
    #[arg(long)]
    pub mocap: PathBuf,
    /// Number of sequences to generate.
    #[arg(long, default_value_t = 400)]
    pub sequences: usize,
    /// Generator seed (same seed, same dataset).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Extra training-only sequences of random primitive stacks (shape
    /// augmentation), numbered after the others, which stay as they are.
    #[arg(long, default_value_t = 0)]
    pub augment: usize,
    /// Output folder (manifest.json + sequences/).
    #[arg(short, long)]
    pub out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.sequences == 0 {
        anyhow::bail!("--sequences must be at least 1");
    }
    let started = Instant::now();
    let generator = Generator::from_mocap_dir(&args.mocap)
        .with_context(|| format!("loading mocap from {}", args.mocap.display()))?;
    let config = GeneratorConfig {
        sequences: args.sequences,
        seed: args.seed,
        augment_sequences: args.augment,
        ..GeneratorConfig::default()
    };
    let sequences = generator.dataset(&config)?;
    let splits = SplitConfig::default();
    let provenance = serde_json::json!({
        "generator_seed": args.seed,
        "sequences": args.sequences,
        "augment_sequences": args.augment,
        "mocap_dir": args.mocap.display().to_string(),
        "mocap_clips": generator.database().clips().iter().map(|c| c.name.clone()).collect::<Vec<_>>(),
        "unseen_object_kinds": splits.unseen.iter().map(|k| k.name()).collect::<Vec<_>>(),
    });
    save_dataset(&args.out, &sequences, &splits, provenance)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let frames: usize = sequences.iter().map(|s| s.motion.frame_count()).sum();
    let count = |split: Split| {
        sequences
            .iter()
            .filter(|s| splits.split_of(s.spec.seed, s.spec.kind) == split)
            .count()
    };
    println!(
        "wrote {} sequences ({frames} frames at 30 fps) to {} in {:.1} s: train {}, validation {}, test {}, unseen_object {}",
        sequences.len(),
        args.out.display(),
        started.elapsed().as_secs_f64(),
        count(Split::Train),
        count(Split::Validation),
        count(Split::Test),
        count(Split::UnseenObject),
    );
    Ok(())
}
