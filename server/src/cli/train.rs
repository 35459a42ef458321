//! `omomo train --stage 1|2 --config small|reference --data DIR --steps N
//! --out DIR`: trains one stage with the reference recipe (L1 on x0, Adam
//! 2e-4, EMA 0.995, uniform timesteps), resuming `OUT/stage{n}-checkpoint`;
//! writes the model bundle into OUT once both stages exist.

use std::path::PathBuf;

use anyhow::Context;
use burn::prelude::Device;
use omomo::canon::CanonHeading;
use omomo::train::cli::{ModelPreset, TrainArgs};
use omomo::train::{ProgressEvent, Stage, TrainProgress};

/// Flags of `omomo train`.
#[derive(clap::Args)]
pub struct Args {
    /// 1 (palms from the object) or 2 (full body from the palms).
    #[arg(long)]
    pub stage: u8,
    /// Network size: `small` (CPU-trainable, the default model) or `reference`.
    #[arg(long, default_value = "small")]
    pub config: String,
    /// Dataset folder written by `omomo data`.
    #[arg(long)]
    pub data: PathBuf,
    /// Target optimizer steps (counting resumed runs).
    #[arg(long)]
    pub steps: usize,
    /// Output folder: checkpoints, statistics, and the bundle.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Windows per step (default 16 small, 32 reference).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Stop this run after this many seconds (checkpointed; run again to resume).
    #[arg(long)]
    pub max_seconds: Option<f64>,
    /// Training seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Model id written into the bundle.
    #[arg(long, default_value = "omomo-custom")]
    pub id: String,
    /// Canonical heading of each window: `object_axes` (the object's own
    /// x-axis; the default model's rule) or `travel` (the object's direction
    /// of travel becomes +x). Train both stages of a bundle with one rule.
    #[arg(long, default_value = "object_axes")]
    pub heading: String,
    /// Fine-tune: start from this stage's weights (e.g.
    /// `models/default/stage1.safetensors`) instead of a random
    /// initialisation. Copy the bundle's `stats.json` into OUT first so the
    /// normalisation stays the one the weights were trained with. Ignored
    /// when OUT already holds a checkpoint (that run is resumed).
    #[arg(long)]
    pub init: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let stage = Stage::from_number(args.stage)
        .with_context(|| format!("unknown stage {}: use 1 or 2", args.stage))?;
    let preset = ModelPreset::from_name(&args.config)
        .with_context(|| format!("unknown config `{}`: use small or reference", args.config))?;
    let heading = CanonHeading::from_name(&args.heading).with_context(|| {
        format!(
            "unknown heading `{}`: use travel or object_axes",
            args.heading
        )
    })?;
    if args.steps == 0 {
        anyhow::bail!("--steps must be at least 1");
    }
    let train_args = TrainArgs {
        stage,
        preset,
        data_dir: args.data.clone(),
        steps: args.steps,
        out_dir: args.out.clone(),
        batch_size: args.batch,
        max_wall_s: args.max_seconds,
        seed: args.seed,
        bundle_id: args.id.clone(),
        heading,
        init_weights: args.init.clone(),
    };
    let device = Device::flex();
    let outcome = omomo::train::cli::run(&train_args, &device, &mut print_progress)
        .with_context(|| format!("training stage {} from {}", args.stage, args.data.display()))?;
    println!(
        "stage {} trained to step {} ({:.2} steps/s, {:.0} s this run); output in {}",
        args.stage,
        outcome.steps_done,
        outcome.steps_per_s,
        outcome.wall_s,
        args.out.display()
    );
    if args.out.join("config.json").is_file() {
        println!(
            "model bundle written: use it with --model {}",
            args.out.display()
        );
    }
    Ok(())
}

fn print_progress(p: &TrainProgress) {
    let tag = match p.event {
        ProgressEvent::Step => "step",
        ProgressEvent::Validation => "val ",
        ProgressEvent::Checkpoint => "ckpt",
        ProgressEvent::Done => "done",
    };
    let val = p
        .val_loss
        .map(|v| format!("  val {v:.4}"))
        .unwrap_or_default();
    let width = 24usize;
    let filled = (p.step * width)
        .checked_div(p.steps)
        .unwrap_or(0)
        .min(width);
    println!(
        "[stage {}] [{}{}] {tag} {:>6}/{}  loss {:.4} (mean {:.4}){val}  {:.2} steps/s  {:.0} s",
        p.stage.number(),
        "#".repeat(filled),
        " ".repeat(width - filled),
        p.step,
        p.steps,
        p.loss,
        p.mean_loss,
        p.steps_per_s,
        p.elapsed_s
    );
}
