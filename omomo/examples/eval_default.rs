//! Evaluates a model bundle (default: `models/default`) on freshly generated
//! interactions (a generator seed never used for training): seen object
//! kinds and the held-out kinds, best-of-N and mean-over-N, with the
//! no-learning baseline and the ground truth as reference rows.
//!
//! ```text
//! cargo run --release -p omomo --example eval_default -- \
//!     [--model models/default] [--mocap ../shared/data/mocap] [--sequences 40] \
//!     [--seed 9001] [--samples 3] [--max-windows 20] [--out eval.json]
//! ```

use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use omomo::bundle::ModelBundle;
use omomo::contact::ContactMode;
use omomo::data::generate::GeneratorConfig;
use omomo::data::store::StoredSequence;
use omomo::data::{Generator, Split, SplitConfig};
use omomo::eval::{Baseline, GroundTruth, Method, PipelineMethod, eval_windows, evaluate, table};
use omomo::pipeline::SynthesisOptions;

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let (mut model, mut mocap) = (
        root.join("models/default"),
        root.join("../shared/data/mocap"),
    );
    let (mut sequences, mut seed, mut samples, mut max_windows) = (40usize, 9001u64, 3u32, 20usize);
    let mut out: Option<PathBuf> = None;
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--model" => model = value()?.into(),
            "--mocap" => mocap = value()?.into(),
            "--sequences" => sequences = value()?.parse()?,
            "--seed" => seed = value()?.parse()?,
            "--samples" => samples = value()?.parse()?,
            "--max-windows" => max_windows = value()?.parse()?,
            "--out" => out = Some(value()?.into()),
            other => return Err(format!("unknown flag {other}").into()),
        }
    }
    let t0 = Instant::now();
    let device = Device::flex();
    let bundle = ModelBundle::load(&model, &device)?;
    let generator = Generator::from_mocap_dir(&mocap)?;
    let splits = SplitConfig::default();
    let seqs = generator.dataset(&GeneratorConfig {
        sequences,
        seed,
        ..GeneratorConfig::default()
    })?;
    let stored = |unseen: bool| -> Vec<StoredSequence> {
        seqs.iter()
            .filter(|s| splits.unseen.contains(&s.spec.kind) == unseen)
            .map(|s| StoredSequence {
                seed: s.spec.seed,
                kind: s.spec.kind,
                verb: s.spec.verb,
                split: if unseen {
                    Split::UnseenObject
                } else {
                    Split::Test
                },
                mesh: s.mesh.clone(),
                track: s.track.clone(),
                motion: s.motion.clone(),
            })
            .collect()
    };
    let mut report = serde_json::Map::new();
    for (label, unseen) in [
        ("seen object kinds (new instances)", false),
        ("unseen object kinds", true),
    ] {
        let mut windows = eval_windows(&stored(unseen));
        // Spread the windows over sequences: every other window.
        windows = windows.into_iter().step_by(2).take(max_windows).collect();
        let options = |contact_mode| SynthesisOptions {
            contact_mode,
            seed,
            ..SynthesisOptions::default()
        };
        let mut default = PipelineMethod::new(
            "default model",
            &bundle,
            &device,
            options(ContactMode::default()),
            samples,
        );
        let mut off = PipelineMethod::new(
            "w/o contact constraints",
            &bundle,
            &device,
            options(ContactMode::Off),
            samples,
        );
        let mut reference = PipelineMethod::new(
            "reference contact mode",
            &bundle,
            &device,
            options(ContactMode::Reference),
            samples,
        );
        let mut base = Baseline {
            db: generator.database(),
        };
        let mut gt = GroundTruth;
        let methods: Vec<&mut dyn Method> =
            vec![&mut default, &mut off, &mut reference, &mut base, &mut gt];
        let mut rows = Vec::new();
        for m in methods {
            let t = Instant::now();
            let row = evaluate(m, &windows, samples);
            println!(
                "{label}: {} done in {:.0} s ({} failures)",
                row.method,
                t.elapsed().as_secs_f64(),
                row.failures.len()
            );
            rows.push(row);
        }
        println!(
            "\n## {label}: {} windows, best of {samples} (mean over {samples})\n\n{}",
            windows.len(),
            table(&rows)
        );
        report.insert(label.to_string(), serde_json::to_value(&rows)?);
    }
    report.insert(
        "model".into(),
        serde_json::json!(model.display().to_string()),
    );
    report.insert("generator_seed".into(), serde_json::json!(seed));
    report.insert(
        "wall_s".into(),
        serde_json::json!(t0.elapsed().as_secs_f64()),
    );
    if let Some(path) = out {
        std::fs::write(path, serde_json::to_vec_pretty(&report)?)?;
    }
    Ok(())
}
