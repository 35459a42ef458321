//! Trains the shipped default model's base (`omomo-default-v2`) from
//! scratch: generates procedural interactions from the CMU mocap in
//! `shared/data/mocap`, trains stage 1 and stage 2 (small config) for a
//! wall-time budget each, and writes a model bundle plus
//! `training_report.json`. The shipped v3 then fine-tunes this stage 1 on
//! the shape-augmented set (`omomo data --augment 175`, `omomo train
//! --stage 1 --init`; the model card has the exact commands).
//!
//! ```text
//! cargo run --release -p omomo --example train_default -- \
//!     [--mocap ../shared/data/mocap] [--out models/default] [--checkpoints DIR] [--sequences 400] [--seed 1] \
//!     [--batch 16] [--stage1-s 1200] [--stage2-s 1200] [--steps 100000]
//! ```
//! Checkpoints (default `target/train-default-ckpt`) are resumed, so running
//! it again trains longer.

use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use omomo::bps::BpsBasis;
use omomo::canon::CanonHeading;
use omomo::data::generate::GeneratorConfig;
use omomo::data::{Generator, Split, SplitConfig};
use omomo::train::cli::{ModelPreset, assemble_bundle, save_stage, write_stats};
use omomo::train::samples::{TrainSequence, canonical_windows, joint_stats};
use omomo::train::{ProgressEvent, Stage, TrainConfig, TrainData, TrainProgress, train_stage};

type Error = Box<dyn std::error::Error>;

/// The default model's canonical heading: the object's own axes.
const HEADING: CanonHeading = CanonHeading::ObjectAxes;

struct Args {
    mocap: PathBuf,
    out: PathBuf,
    checkpoints: PathBuf,
    sequences: usize,
    seed: u64,
    batch: usize,
    budget_s: [f64; 2],
    steps: usize,
}

fn parse() -> Result<Args, Error> {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let mut a = Args {
        mocap: root.join("../shared/data/mocap"),
        out: root.join("models/default"),
        checkpoints: root.join("target/train-default-ckpt"),
        sequences: 400,
        seed: 1,
        batch: 16,
        budget_s: [1200.0, 1200.0],
        steps: 100_000,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--mocap" => a.mocap = value()?.into(),
            "--out" => a.out = value()?.into(),
            "--checkpoints" => a.checkpoints = value()?.into(),
            "--sequences" => a.sequences = value()?.parse()?,
            "--seed" => a.seed = value()?.parse()?,
            "--batch" => a.batch = value()?.parse()?,
            "--stage1-s" => a.budget_s[0] = value()?.parse()?,
            "--stage2-s" => a.budget_s[1] = value()?.parse()?,
            "--steps" => a.steps = value()?.parse()?,
            other => return Err(format!("unknown flag {other}").into()),
        }
    }
    Ok(a)
}

fn print_progress(p: &TrainProgress) {
    let val = p
        .val_loss
        .map(|v| format!(" val {v:.4}"))
        .unwrap_or_default();
    let tag = match p.event {
        ProgressEvent::Step => "step",
        ProgressEvent::Validation => "val ",
        ProgressEvent::Checkpoint => "ckpt",
        ProgressEvent::Done => "done",
    };
    println!(
        "[stage {}] {tag} {:>6}/{} loss {:.4} (mean {:.4}){val} {:.2} steps/s {:.0} s",
        p.stage.number(),
        p.step,
        p.steps,
        p.loss,
        p.mean_loss,
        p.steps_per_s,
        p.elapsed_s
    );
}

fn main() -> Result<(), Error> {
    let args = parse()?;
    let t0 = Instant::now();
    let generator = Generator::from_mocap_dir(&args.mocap)?;
    let gen_cfg = GeneratorConfig {
        sequences: args.sequences,
        seed: args.seed,
        ..GeneratorConfig::default()
    };
    let sequences = generator.dataset(&gen_cfg)?;
    let splits = SplitConfig::default();
    let of = |split: Split| -> Vec<TrainSequence> {
        sequences
            .iter()
            .filter(|s| splits.split_of(s.spec.seed, s.spec.kind) == split)
            .filter_map(|s| TrainSequence::from_motion(&s.motion))
            .collect()
    };
    let (train_seqs, val_seqs) = (of(Split::Train), of(Split::Validation));
    let counts: Vec<(String, usize)> = [
        Split::Train,
        Split::Validation,
        Split::Test,
        Split::UnseenObject,
    ]
    .into_iter()
    .map(|s| {
        (
            s.name().to_string(),
            sequences
                .iter()
                .filter(|q| splits.split_of(q.spec.seed, q.spec.kind) == s)
                .count(),
        )
    })
    .collect();
    let frames: usize = sequences.iter().map(|s| s.motion.frame_count()).sum();
    println!(
        "generated {} sequences ({frames} frames) in {:.0} s: {counts:?}",
        sequences.len(),
        t0.elapsed().as_secs_f64()
    );
    drop(sequences);

    let device = Device::flex();
    let basis = BpsBasis::reference();
    let t_windows = Instant::now();
    let body_train = canonical_windows(&train_seqs, &basis, false, HEADING)?;
    let body_val = canonical_windows(&val_seqs, &basis, false, HEADING)?;
    let stats = joint_stats(&body_train)?;
    std::fs::create_dir_all(&args.out)?;
    write_stats(&args.out.join("stats.json"), &stats)?;
    println!(
        "{} train / {} validation windows",
        body_train.len(),
        body_val.len()
    );

    let mut report = serde_json::Map::new();
    for (k, stage) in [Stage::Palms, Stage::Body].into_iter().enumerate() {
        let data = match stage {
            Stage::Palms => {
                let t = Instant::now();
                let train = canonical_windows(&train_seqs, &basis, true, HEADING)?;
                let val = canonical_windows(&val_seqs, &basis, true, HEADING)?;
                println!(
                    "BPS of {} windows in {:.0} s",
                    train.len() + val.len(),
                    t.elapsed().as_secs_f64()
                );
                TrainData::new(stage, &train, &val, stats.clone())?
            }
            Stage::Body => TrainData::new(stage, &body_train, &body_val, stats.clone())?,
        };
        let mut cfg = TrainConfig::reference(stage, ModelPreset::Small.config(stage));
        cfg.batch_size = args.batch;
        cfg.steps = args.steps;
        cfg.max_wall_s = Some(args.budget_s[k]);
        cfg.seed = args.seed + k as u64;
        cfg.log_every = 25;
        cfg.val_every = 250;
        cfg.checkpoint_every = 500;
        cfg.checkpoint_dir = Some(args.checkpoints.join(format!("stage{}", stage.number())));
        let outcome = train_stage(&cfg, &data, &device, &mut print_progress)?;
        save_stage(&args.out, stage, &cfg.model, &outcome.ema_model)?;
        let total_wall = omomo::train::checkpoint::recorded_wall_s(
            cfg.checkpoint_dir.as_ref().expect("set above"),
        );
        report.insert(
            format!("stage{}", stage.number()),
            serde_json::json!({
                "steps": outcome.steps_done,
                "batch_size": cfg.batch_size,
                "steps_per_s_this_run": outcome.steps_per_s,
                "wall_s_this_run": outcome.wall_s,
                "wall_s_all_runs": total_wall,
                "final_train_loss": outcome.final_loss,
                "final_val_loss": outcome.val_loss,
                "train_windows": data.len().0,
                "val_windows": data.len().1,
                "history": outcome.history,
            }),
        );
    }
    let written = assemble_bundle(&args.out, "omomo-default-v2", HEADING, &device)?;
    report.insert(
        "data".into(),
        serde_json::json!({
            "generator_seed": args.seed,
            "sequences_per_split": counts,
            "frames": frames,
            "mocap_clips": omomo::data::generate::DEFAULT_MOCAP_CLIPS,
            "unseen_object_kinds": splits.unseen.iter().map(|k| k.name()).collect::<Vec<_>>(),
            "window_seconds": t_windows.elapsed().as_secs_f64(),
        }),
    );
    report.insert(
        "total_wall_s".into(),
        serde_json::json!(t0.elapsed().as_secs_f64()),
    );
    std::fs::write(
        args.out.join("training_report.json"),
        serde_json::to_vec_pretty(&report)?,
    )?;
    println!(
        "bundle written: {written}; total {:.0} s",
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
