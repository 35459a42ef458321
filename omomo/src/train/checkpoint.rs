//! Resumable checkpoints of one stage:
//!
//! ```text
//! DIR/state.json          CheckpointFileV1: stage, step, EMA counter, history, wall time, model config
//! DIR/online.bpk          online weights with their parameter ids (Burnpack)
//! DIR/optimizer.bin       Adam moments, keyed by those ids
//! DIR/ema.safetensors     the EMA weights (what a bundle ships)
//! ```

use std::path::Path;

use burn::optim::ModuleOptimizer;
use burn::prelude::*;
use burn::store::{BurnpackStore, ModuleSnapshot, SafetensorsStore};
use serde::{Deserialize, Serialize};

use crate::denoiser::{Denoiser, DenoiserConfig};

use super::ema::{Ema, parameters};
use super::{Stage, TrainConfig, TrainError};

const FORMAT: &str = "omomo-train-checkpoint";
const VERSION: u32 = 1;

/// Counters and history carried across runs.
#[derive(Debug, Clone)]
pub struct CheckpointState {
    /// The stage.
    pub stage: Stage,
    /// Optimizer steps done.
    pub step: usize,
    /// `(step, mean train loss, validation loss)` per report.
    pub history: Vec<(usize, f32, Option<f32>)>,
    /// Wall time of all runs up to the last save, seconds.
    pub wall_s: f64,
    /// Elapsed time of this run at the last save (bookkeeping).
    pub wall_mark: f64,
    /// The network.
    pub model: DenoiserConfig,
}

impl CheckpointState {
    /// Fresh state for `cfg`.
    pub fn new(cfg: &TrainConfig) -> Self {
        Self {
            stage: cfg.stage,
            step: 0,
            history: Vec::new(),
            wall_s: 0.0,
            wall_mark: 0.0,
            model: cfg.model.clone(),
        }
    }
}

#[derive(Debug, Serialize, Deserialize)]
struct CheckpointFileV1 {
    format: String,
    version: u32,
    stage: Stage,
    step: usize,
    ema_step: u64,
    history: Vec<(usize, f32, Option<f32>)>,
    wall_s: f64,
    model: DenoiserConfig,
}

fn err(path: &Path, message: impl ToString) -> TrainError {
    TrainError::Checkpoint {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// Writes a checkpoint into `dir` (created if needed).
pub fn save(
    dir: &Path,
    model: &Denoiser,
    optim: &ModuleOptimizer,
    ema: &Ema,
    state: &CheckpointState,
) -> Result<(), TrainError> {
    std::fs::create_dir_all(dir).map_err(|e| err(dir, e))?;
    let online = dir.join("online.bpk");
    let mut store = BurnpackStore::from_file(&online)
        .overwrite(true)
        .auto_extension(false);
    model.save_into(&mut store).map_err(|e| err(&online, e))?;
    let opt = dir.join("optimizer.bin");
    optim.save(&opt).map_err(|e| err(&opt, format!("{e:?}")))?;
    let ema_path = dir.join("ema.safetensors");
    let mut store = SafetensorsStore::from_file(&ema_path).overwrite(true);
    ema.model(model)
        .save_into(&mut store)
        .map_err(|e| err(&ema_path, e))?;
    let file = CheckpointFileV1 {
        format: FORMAT.into(),
        version: VERSION,
        stage: state.stage,
        step: state.step,
        ema_step: ema.step(),
        history: state.history.clone(),
        wall_s: state.wall_s,
        model: state.model.clone(),
    };
    let path = dir.join("state.json");
    let json = serde_json::to_vec_pretty(&file).map_err(|e| err(&path, e))?;
    // Written last: a checkpoint without state.json is ignored on resume.
    std::fs::write(&path, json).map_err(|e| err(&path, e))
}

/// The wall time recorded in the checkpoint in `dir`, if there is one.
pub fn recorded_wall_s(dir: &Path) -> Option<f64> {
    let bytes = std::fs::read(dir.join("state.json")).ok()?;
    serde_json::from_slice::<CheckpointFileV1>(&bytes)
        .ok()
        .map(|f| f.wall_s)
}

/// Loads the checkpoint in `dir` onto the autodiff device `ad`; `None` when
/// there is none.
#[allow(clippy::type_complexity)]
pub fn load(
    dir: &Path,
    cfg: &TrainConfig,
    ad: &Device,
) -> Result<Option<(Denoiser, ModuleOptimizer, Ema, CheckpointState)>, TrainError> {
    let path = dir.join("state.json");
    if !path.is_file() {
        return Ok(None);
    }
    let bytes = std::fs::read(&path).map_err(|e| err(&path, e))?;
    let file: CheckpointFileV1 = serde_json::from_slice(&bytes).map_err(|e| err(&path, e))?;
    if file.format != FORMAT || file.version != VERSION {
        return Err(err(
            &path,
            format!(
                "expected {FORMAT} v{VERSION}, found {} v{}",
                file.format, file.version
            ),
        ));
    }
    if file.stage != cfg.stage {
        return Err(err(
            &path,
            format!(
                "checkpoint is stage {}, run is stage {}",
                file.stage.number(),
                cfg.stage.number()
            ),
        ));
    }
    let same_model =
        serde_json::to_value(&file.model).ok() == serde_json::to_value(&cfg.model).ok();
    if !same_model {
        return Err(err(&path, "checkpoint model config differs from the run's"));
    }
    let online = dir.join("online.bpk");
    let mut model = cfg.model.init(ad);
    let mut store = BurnpackStore::from_file(&online).auto_extension(false);
    let result = model.load_from(&mut store).map_err(|e| err(&online, e))?;
    if !result.missing.is_empty() || !result.errors.is_empty() {
        return Err(err(
            &online,
            format!("missing {:?}, errors {:?}", result.missing, result.errors),
        ));
    }
    let opt = dir.join("optimizer.bin");
    let optim = burn::optim::AdamConfig::new()
        .with_epsilon(1e-8)
        .init()
        .load(&opt)
        .map_err(|e| err(&opt, format!("{e:?}")))?;
    let ema_path = dir.join("ema.safetensors");
    let mut ema_model = cfg.model.init(&ad.clone());
    let mut store = SafetensorsStore::from_file(&ema_path);
    ema_model
        .load_from(&mut store)
        .map_err(|e| err(&ema_path, e))?;
    let ema = Ema::restore(cfg.ema, file.ema_step, parameters(&ema_model));
    Ok(Some((
        model,
        optim,
        ema,
        CheckpointState {
            stage: file.stage,
            step: file.step,
            history: file.history,
            wall_s: file.wall_s,
            wall_mark: 0.0,
            model: file.model,
        },
    )))
}
