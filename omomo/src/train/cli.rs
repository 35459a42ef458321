//! `omomo train`: one stage from a dataset folder into an output folder that
//! becomes a model bundle once both stages are there.
//!
//! ```text
//! OUT/stats.json                 shared normalisation (written by the first stage run)
//! OUT/stage{1,2}-checkpoint/     resumable checkpoint (see `checkpoint.rs`)
//! OUT/config.json, stage1.safetensors, stage2.safetensors
//!                                the bundle, (re)written when both stages exist
//! ```

use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};

use crate::bps::BpsBasis;
use crate::bundle::{
    DEFAULT_OVERLAP_FRAMES, ModelBundle, REFERENCE_WINDOW_FRAMES, SamplerDefaults,
};
use crate::canon::CanonHeading;
use crate::data::Split;
use crate::data::store::load_dataset;
use crate::denoiser::{Denoiser, DenoiserConfig};
use crate::normalize::JointStats;
use crate::schedule::{REFERENCE_TIMESTEPS, Schedule};

use super::samples::{TrainSequence, canonical_windows, joint_stats};
use super::{Stage, TrainConfig, TrainData, TrainError, TrainOutcome, TrainProgress, train_stage};

/// Network size presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelPreset {
    /// d_model 256, 2 layers, 4×64 heads (CPU-trainable).
    Small,
    /// The release: d_model 512, 4 layers, 4×256 heads.
    Reference,
}

impl ModelPreset {
    /// The network of `stage` at this size.
    pub fn config(self, stage: Stage) -> DenoiserConfig {
        match (self, stage) {
            (ModelPreset::Small, Stage::Palms) => DenoiserConfig::small_stage1(),
            (ModelPreset::Small, Stage::Body) => DenoiserConfig::small_stage2(),
            (ModelPreset::Reference, Stage::Palms) => DenoiserConfig::reference_stage1(),
            (ModelPreset::Reference, Stage::Body) => DenoiserConfig::reference_stage2(),
        }
    }

    /// Parses `small` or `reference`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "small" => Some(ModelPreset::Small),
            "reference" => Some(ModelPreset::Reference),
            _ => None,
        }
    }
}

/// Arguments of `omomo train`.
#[derive(Debug, Clone)]
pub struct TrainArgs {
    /// Stage to train.
    pub stage: Stage,
    /// Network size.
    pub preset: ModelPreset,
    /// Dataset folder ([`crate::data::store`]).
    pub data_dir: PathBuf,
    /// Target step count.
    pub steps: usize,
    /// Output folder.
    pub out_dir: PathBuf,
    /// Windows per step (default: 16 for small, 32 for reference).
    pub batch_size: Option<usize>,
    /// Wall-time budget of this run, seconds.
    pub max_wall_s: Option<f64>,
    /// Seed.
    pub seed: u64,
    /// Bundle id written into `config.json`.
    pub bundle_id: String,
    /// Canonical heading rule of the training windows, written into the
    /// bundle (train both stages of one bundle with the same rule; a stage 2
    /// trained with `ObjectAxes` saw every heading and serves either).
    pub heading: CanonHeading,
    /// Start a run without a checkpoint from these stage weights
    /// (fine-tuning) instead of a random initialisation.
    pub init_weights: Option<PathBuf>,
}

fn read_stats(path: &Path) -> Result<Option<JointStats>, TrainError> {
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(path).map_err(|e| TrainError::Checkpoint {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(Some(JointStats::from_json(&text)?))
}

/// Writes `stats` as `stats.json` (the bundle's schema).
pub fn write_stats(path: &Path, stats: &JointStats) -> Result<(), TrainError> {
    std::fs::write(path, stats.to_json()?).map_err(|e| TrainError::Checkpoint {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), TrainError> {
    let io = |m: String| TrainError::Checkpoint {
        path: path.to_path_buf(),
        message: m,
    };
    let json = serde_json::to_vec_pretty(value).map_err(|e| io(e.to_string()))?;
    std::fs::write(path, json).map_err(|e| io(e.to_string()))
}

/// Saves a trained stage's EMA weights as `OUT/stage{n}.safetensors` plus
/// its config, for [`assemble_bundle`].
pub fn save_stage(
    out: &Path,
    stage: Stage,
    config: &DenoiserConfig,
    model: &Denoiser,
) -> Result<(), TrainError> {
    std::fs::create_dir_all(out).map_err(|e| TrainError::Checkpoint {
        path: out.to_path_buf(),
        message: e.to_string(),
    })?;
    let path = out.join(format!("stage{}.safetensors", stage.number()));
    let mut store = SafetensorsStore::from_file(&path).overwrite(true);
    model
        .save_into(&mut store)
        .map_err(|e| TrainError::Checkpoint {
            path: path.clone(),
            message: e.to_string(),
        })?;
    write_json(
        &out.join(format!("stage{}.config.json", stage.number())),
        config,
    )
}

fn load_stage(
    out: &Path,
    stage: Stage,
    device: &Device,
) -> Result<Option<(DenoiserConfig, Denoiser)>, TrainError> {
    let cfg_path = out.join(format!("stage{}.config.json", stage.number()));
    let weights = out.join(format!("stage{}.safetensors", stage.number()));
    if !cfg_path.is_file() || !weights.is_file() {
        return Ok(None);
    }
    let err = |path: &Path, m: String| TrainError::Checkpoint {
        path: path.to_path_buf(),
        message: m,
    };
    let bytes = std::fs::read(&cfg_path).map_err(|e| err(&cfg_path, e.to_string()))?;
    let config: DenoiserConfig =
        serde_json::from_slice(&bytes).map_err(|e| err(&cfg_path, e.to_string()))?;
    let mut model = config.init(device);
    let mut store = SafetensorsStore::from_file(&weights);
    let result = model
        .load_from(&mut store)
        .map_err(|e| err(&weights, e.to_string()))?;
    if !result.missing.is_empty() {
        return Err(err(
            &weights,
            format!("missing tensors {:?}", result.missing),
        ));
    }
    Ok(Some((config, model)))
}

/// Writes the bundle into `out` when both stages and `stats.json` are
/// there; returns whether it did.
pub fn assemble_bundle(
    out: &Path,
    id: &str,
    heading: CanonHeading,
    device: &Device,
) -> Result<bool, TrainError> {
    let (Some((c1, m1)), Some((c2, m2)), Some(stats)) = (
        load_stage(out, Stage::Palms, device)?,
        load_stage(out, Stage::Body, device)?,
        read_stats(&out.join("stats.json"))?,
    ) else {
        return Ok(false);
    };
    let bundle = ModelBundle {
        id: id.to_string(),
        stage1_config: c1,
        stage1: m1,
        stage2_config: c2,
        stage2: m2,
        stats,
        basis: BpsBasis::reference(),
        sampler: SamplerDefaults::default(),
        window_frames: REFERENCE_WINDOW_FRAMES,
        overlap_frames: DEFAULT_OVERLAP_FRAMES,
        schedule: Schedule::cosine(REFERENCE_TIMESTEPS),
        // Trained in the object's canonical frame (`CanonFrame::for_window`).
        object_placement: glam::Vec2::ZERO,
        canonical_heading: heading,
        packed: Default::default(),
    };
    bundle.save(out)?;
    Ok(true)
}

/// `omomo train`: loads the train and validation splits of `args.data_dir`,
/// trains `args.stage` (resuming `OUT/stage{n}-checkpoint`), saves the stage
/// and assembles the bundle when both stages are done.
pub fn run(
    args: &TrainArgs,
    device: &Device,
    progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainOutcome, TrainError> {
    let to_seqs = |split: Split| -> Result<Vec<TrainSequence>, TrainError> {
        Ok(load_dataset(&args.data_dir, &[split])?
            .iter()
            .filter_map(|s| TrainSequence::from_motion(&s.motion))
            .collect())
    };
    let train_seqs = to_seqs(Split::Train)?;
    let val_seqs = to_seqs(Split::Validation)?;
    let basis = BpsBasis::reference();
    let with_bps = args.stage == Stage::Palms;
    let train_windows = canonical_windows(&train_seqs, &basis, with_bps, args.heading)?;
    let val_windows = canonical_windows(&val_seqs, &basis, with_bps, args.heading)?;
    let stats_path = args.out_dir.join("stats.json");
    let stats = match read_stats(&stats_path)? {
        Some(s) => s,
        None => {
            let s = joint_stats(&train_windows)?;
            std::fs::create_dir_all(&args.out_dir).map_err(|e| TrainError::Checkpoint {
                path: args.out_dir.clone(),
                message: e.to_string(),
            })?;
            write_stats(&stats_path, &s)?;
            s
        }
    };
    let data = TrainData::new(args.stage, &train_windows, &val_windows, stats)?;
    drop(train_windows);
    drop(val_windows);
    let mut cfg = TrainConfig::reference(args.stage, args.preset.config(args.stage));
    cfg.steps = args.steps;
    cfg.batch_size = args.batch_size.unwrap_or(match args.preset {
        ModelPreset::Small => 16,
        ModelPreset::Reference => 32,
    });
    cfg.max_wall_s = args.max_wall_s;
    cfg.seed = args.seed;
    cfg.checkpoint_dir = Some(
        args.out_dir
            .join(format!("stage{}-checkpoint", args.stage.number())),
    );
    cfg.init_weights = args.init_weights.clone();
    let outcome = train_stage(&cfg, &data, device, progress)?;
    save_stage(&args.out_dir, args.stage, &cfg.model, &outcome.ema_model)?;
    assemble_bundle(&args.out_dir, &args.bundle_id, args.heading, device)?;
    Ok(outcome)
}
