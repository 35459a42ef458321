//! `omomo eval --model DIR --data DIR --mocap DIR`: the paper's metrics on
//! the held-out splits of a dataset from `omomo data`, for the model with
//! its contact modes, with ground-truth hands (OMOMO-GT), the no-learning
//! baseline and the ground truth; prints
//! a table per split and writes JSON.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use burn::prelude::Device;
use omomo::bundle::ModelBundle;
use omomo::contact::{ContactMode, HysteresisConfig};
use omomo::data::store::load_dataset;
use omomo::data::{Generator, Split};
use omomo::eval::{Baseline, GroundTruth, Method, PipelineMethod, eval_windows, evaluate, table};
use omomo::pipeline::{Stage1Pick, SynthesisOptions};
use omomo::sampler::SamplerKind;

/// Row names of `--rows`, in table order.
const ROWS: [&str; 6] = [
    "model",
    "no-contact",
    "reference-contact",
    "gt-hands",
    "baseline",
    "truth",
];

/// Flags of `omomo eval`.
#[derive(clap::Args)]
pub struct Args {
    /// Model bundle (default: the shipped `models/default`).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Dataset folder written by `omomo data`.
    #[arg(long)]
    pub data: PathBuf,
    /// Mocap folder the dataset was generated from (drives the baseline).
    #[arg(long)]
    pub mocap: PathBuf,
    /// Splits to score, comma separated.
    #[arg(long, default_value = "test,unseen_object")]
    pub splits: String,
    /// Samples per window (best-of-N and mean over N are both reported).
    #[arg(long, default_value_t = 3)]
    pub samples: u32,
    /// At most this many windows per split (spread over the sequences).
    #[arg(long)]
    pub max_windows: Option<usize>,
    /// DDIM steps (default: the bundle's).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Seed of the model's noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Score only the default-model row (e.g. for a sampler-step sweep);
    /// the same as `--rows model`.
    #[arg(long)]
    pub model_only: bool,
    /// Rows to score, comma separated, in table order: model, no-contact,
    /// reference-contact, gt-hands, baseline, truth (default: all).
    #[arg(long, value_delimiter = ',')]
    pub rows: Option<Vec<String>>,
    /// Stage-1 candidates per sample (default: the bundle's).
    #[arg(long)]
    pub candidates: Option<usize>,
    /// How the candidates become one palm trajectory: `mean` or
    /// `hold-cost` (the most plausible hold) (default: the bundle's).
    #[arg(long)]
    pub pick: Option<String>,
    /// How far free palms move towards a person standing behind the
    /// object's travel, 0–1 (default: the contact solver's).
    #[arg(long)]
    pub free_stance: Option<f32>,
    /// Frames before the object's motion in which it already counts as
    /// held (default: the contact solver's).
    #[arg(long)]
    pub grip_margin: Option<usize>,
    /// Frames after the object's motion in which it still counts as held
    /// (default: the contact solver's).
    #[arg(long)]
    pub release_margin: Option<usize>,
    /// Write the report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let splits = args
        .splits
        .split(',')
        .map(|name| {
            Split::from_name(name.trim()).with_context(|| {
                format!("unknown split `{name}`: use train, validation, test or unseen_object")
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    if args.samples == 0 {
        anyhow::bail!("--samples must be at least 1");
    }
    let wanted: Vec<String> = match (&args.rows, args.model_only) {
        (Some(rows), false) => rows.iter().map(|r| r.trim().to_string()).collect(),
        (None, true) => vec!["model".to_string()],
        (None, false) => ROWS.iter().map(|r| r.to_string()).collect(),
        (Some(_), true) => anyhow::bail!("--rows and --model-only exclude each other"),
    };
    if let Some(bad) = wanted.iter().find(|r| !ROWS.contains(&r.as_str())) {
        anyhow::bail!("unknown row `{bad}`: use {}", ROWS.join(", "));
    }
    let model_dir = args
        .model
        .clone()
        .unwrap_or_else(|| super::default_model_dir(Path::new("models/default")));
    let device = Device::flex();
    let bundle = ModelBundle::load(&model_dir, &device)
        .with_context(|| format!("loading model bundle {}", model_dir.display()))?;
    let generator = Generator::from_mocap_dir(&args.mocap)
        .with_context(|| format!("loading mocap from {}", args.mocap.display()))?;
    let sampler = match (args.steps, bundle.sampler.kind) {
        (Some(steps), _) => SamplerKind::Ddim { steps },
        (None, kind) => kind,
    };
    let stage1_pick = match args.pick.as_deref() {
        None => bundle.sampler.stage1_pick,
        Some(name) => Stage1Pick::from_name(name)
            .with_context(|| format!("unknown --pick `{name}`: use mean or hold-cost"))?,
    };
    let defaults = HysteresisConfig::default();
    let model_contact = ContactMode::Hysteresis(HysteresisConfig {
        free_stance: args.free_stance.unwrap_or(defaults.free_stance),
        moving_margin_frames: args.grip_margin.unwrap_or(defaults.moving_margin_frames),
        release_margin_frames: args
            .release_margin
            .unwrap_or(defaults.release_margin_frames),
        ..defaults
    });
    let options = |contact_mode| SynthesisOptions {
        sampler,
        contact_mode,
        seed: args.seed,
        stage1_candidates: args.candidates.unwrap_or(bundle.sampler.stage1_candidates),
        stage1_pick,
        ..SynthesisOptions::default()
    };
    let mut report = serde_json::Map::new();
    for split in splits {
        let sequences = load_dataset(&args.data, &[split]).with_context(|| {
            format!("loading split {} of {}", split.name(), args.data.display())
        })?;
        let mut windows = eval_windows(&sequences);
        if let Some(max) = args.max_windows
            && windows.len() > max
        {
            let stride = windows.len().div_ceil(max);
            windows = windows.into_iter().step_by(stride).take(max).collect();
        }
        if windows.is_empty() {
            anyhow::bail!(
                "split {} of {} has no windows",
                split.name(),
                args.data.display()
            );
        }
        let mut model = PipelineMethod::new(
            "default model",
            &bundle,
            &device,
            options(model_contact),
            args.samples,
        );
        let mut no_contact = PipelineMethod::new(
            "w/o contact constraints",
            &bundle,
            &device,
            options(ContactMode::Off),
            args.samples,
        );
        let mut reference = PipelineMethod::new(
            "reference contact mode",
            &bundle,
            &device,
            options(ContactMode::Reference),
            args.samples,
        );
        let mut gt_hands = PipelineMethod::new(
            "with ground-truth hands",
            &bundle,
            &device,
            options(ContactMode::Off),
            args.samples,
        )
        .with_ground_truth_palms();
        let mut baseline = Baseline {
            db: generator.database(),
        };
        let mut truth = GroundTruth;
        let all: [&mut dyn Method; 6] = [
            &mut model,
            &mut no_contact,
            &mut reference,
            &mut gt_hands,
            &mut baseline,
            &mut truth,
        ];
        let methods: Vec<&mut dyn Method> = all
            .into_iter()
            .zip(ROWS)
            .filter(|(_, name)| wanted.iter().any(|r| r == name))
            .map(|(m, _)| m)
            .collect();
        let mut rows = Vec::new();
        for method in methods {
            let t = Instant::now();
            let row = evaluate(method, &windows, args.samples);
            eprintln!(
                "{}: {} in {:.0} s ({} failures)",
                split.name(),
                row.method,
                t.elapsed().as_secs_f64(),
                row.failures.len()
            );
            rows.push(row);
        }
        println!(
            "\n## {}: {} windows, best of {n} (mean over {n})\n\n{}",
            split.name(),
            windows.len(),
            table(&rows),
            n = args.samples
        );
        report.insert(
            split.name().to_string(),
            serde_json::json!({ "windows": windows.len(), "rows": rows }),
        );
    }
    report.insert("model".into(), serde_json::json!(bundle.id));
    report.insert(
        "model_dir".into(),
        serde_json::json!(model_dir.display().to_string()),
    );
    report.insert(
        "data".into(),
        serde_json::json!(args.data.display().to_string()),
    );
    report.insert("samples".into(), serde_json::json!(args.samples));
    report.insert(
        "wall_s".into(),
        serde_json::json!(started.elapsed().as_secs_f64()),
    );
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_vec_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
