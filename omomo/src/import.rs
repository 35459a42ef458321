//! Import of the released OMOMO checkpoints (`pretrained_models/stage{1,2}/model.pt`),
//! the BPS basis (`manip/data/bps.pt`) and the normalisation statistics into
//! a [`ModelBundle`].
//!
//! A trainer checkpoint is a `torch.save` zip of
//! `{'step', 'model': state_dict, 'ema': EMA state_dict, 'scaler'}`; the EMA
//! state (ema-pytorch 0.0.10) holds `online_model.*` and `ema_model.*`.
//! Inference in the reference uses `ema.ema_model`, so its weights are
//! preferred; `model.*` and a bare state_dict are the fallbacks
//! ([`WEIGHT_PREFIXES`]). The file is read by burn-store's pure-Rust pickle
//! reader: no Python, no libtorch.
//!
//! Keys map to [`Denoiser`] fields through one table, [`RENAME_TABLE`].
//! Linear weights are transposed (PyTorch `[out, in]`, burn `[in, out]`),
//! 1×1 Conv1d weights `[out, in, 1]` are squeezed and transposed (the
//! denoiser runs them as linear layers), LayerNorm `weight`/`bias` become
//! `gamma`/`beta`. The frozen position table and the diffusion buffers are
//! not loaded but *checked*: they must equal what [`Denoiser`] and
//! [`Schedule`] compute, otherwise the checkpoint was trained with another
//! setup and is refused.
//!
//! The statistics pickle (`min_max_mean_std_data_window_120_cano_joints24.p`)
//! holds numpy arrays, which the pickle reader cannot decode;
//! `tools/torch_reference/convert_stats.py` turns it into the bundle's
//! `stats.json` first ([`crate::bundle::StatsFile`]).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::pytorch_reader::{PytorchError, PytorchReader};
use burn::store::{ModuleSnapshot, bridge};

use crate::bps::BpsBasis;
use crate::bundle::{
    BundleError, DEFAULT_OVERLAP_FRAMES, ModelBundle, REFERENCE_OBJECT_PLACEMENT,
    REFERENCE_WINDOW_FRAMES, SamplerDefaults,
};
use crate::denoiser::{Denoiser, DenoiserConfig};
use crate::normalize::JointStats;
use crate::schedule::Schedule;

/// Key prefixes tried in order: the EMA weights, the online weights, a bare state_dict.
pub const WEIGHT_PREFIXES: [&str; 3] = ["ema.ema_model.", "model.", ""];

/// How a checkpoint tensor becomes a denoiser parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transform {
    /// `[out, in]` → `[in, out]`.
    Transpose,
    /// A 1×1 Conv1d weight `[out, in, 1]` → `[in, out]`.
    SqueezeTranspose,
    /// Copied as is (biases, LayerNorm scale and shift).
    Copy,
}

/// The rename table: reference key (after the prefix) → denoiser field
/// path, `{i}` standing for the layer index.
pub const RENAME_TABLE: &[(&str, &str, Transform)] = &[
    (
        "bps_encoder.0.weight",
        "bps_encoder.linear_1.weight",
        Transform::Transpose,
    ),
    (
        "bps_encoder.0.bias",
        "bps_encoder.linear_1.bias",
        Transform::Copy,
    ),
    (
        "bps_encoder.2.weight",
        "bps_encoder.linear_2.weight",
        Transform::Transpose,
    ),
    (
        "bps_encoder.2.bias",
        "bps_encoder.linear_2.bias",
        Transform::Copy,
    ),
    (
        "denoise_fn.time_mlp.1.weight",
        "time_mlp.linear_1.weight",
        Transform::Transpose,
    ),
    (
        "denoise_fn.time_mlp.1.bias",
        "time_mlp.linear_1.bias",
        Transform::Copy,
    ),
    (
        "denoise_fn.time_mlp.3.weight",
        "time_mlp.linear_2.weight",
        Transform::Transpose,
    ),
    (
        "denoise_fn.time_mlp.3.bias",
        "time_mlp.linear_2.bias",
        Transform::Copy,
    ),
    (
        "denoise_fn.motion_transformer.start_conv.weight",
        "start_conv.weight",
        Transform::SqueezeTranspose,
    ),
    (
        "denoise_fn.motion_transformer.start_conv.bias",
        "start_conv.bias",
        Transform::Copy,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.self_attn.w_q.weight",
        "layers.{i}.attention.w_q.weight",
        Transform::Transpose,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.self_attn.w_q.bias",
        "layers.{i}.attention.w_q.bias",
        Transform::Copy,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.self_attn.w_k.weight",
        "layers.{i}.attention.w_k.weight",
        Transform::Transpose,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.self_attn.w_k.bias",
        "layers.{i}.attention.w_k.bias",
        Transform::Copy,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.self_attn.w_v.weight",
        "layers.{i}.attention.w_v.weight",
        Transform::Transpose,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.self_attn.w_v.bias",
        "layers.{i}.attention.w_v.bias",
        Transform::Copy,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.self_attn.fc.weight",
        "layers.{i}.attention.fc.weight",
        Transform::Transpose,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.self_attn.fc.bias",
        "layers.{i}.attention.fc.bias",
        Transform::Copy,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.self_attn.layer_norm.weight",
        "layers.{i}.attention.layer_norm.gamma",
        Transform::Copy,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.self_attn.layer_norm.bias",
        "layers.{i}.attention.layer_norm.beta",
        Transform::Copy,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.pos_ffn.w_1.weight",
        "layers.{i}.ffn.w_1.weight",
        Transform::SqueezeTranspose,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.pos_ffn.w_1.bias",
        "layers.{i}.ffn.w_1.bias",
        Transform::Copy,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.pos_ffn.w_2.weight",
        "layers.{i}.ffn.w_2.weight",
        Transform::SqueezeTranspose,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.pos_ffn.w_2.bias",
        "layers.{i}.ffn.w_2.bias",
        Transform::Copy,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.pos_ffn.layer_norm.weight",
        "layers.{i}.ffn.layer_norm.gamma",
        Transform::Copy,
    ),
    (
        "denoise_fn.motion_transformer.layer_stack.{i}.pos_ffn.layer_norm.bias",
        "layers.{i}.ffn.layer_norm.beta",
        Transform::Copy,
    ),
    (
        "denoise_fn.linear_out.weight",
        "linear_out.weight",
        Transform::Transpose,
    ),
    (
        "denoise_fn.linear_out.bias",
        "linear_out.bias",
        Transform::Copy,
    ),
];

/// The frozen sinusoid table, checked against [`Denoiser::position_table`].
const POSITION_TABLE_KEY: &str = "denoise_fn.motion_transformer.position_vec.weight";
/// A loss weight buffer with no use at inference (γ = 0 makes it 1).
const IGNORED_BUFFERS: &[&str] = &["p2_loss_weight"];
/// Largest tolerated difference between stored and recomputed constants
/// (f32 storage of f64 values; relative for the schedule).
const CONSTANT_TOLERANCE: f64 = 1e-5;

/// Errors of an import.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ImportError {
    /// The file is not a readable PyTorch checkpoint.
    #[error("cannot read checkpoint {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The reader's error.
        #[source]
        source: PytorchError,
    },
    /// No key of the checkpoint starts with a known prefix and names a weight.
    #[error("no denoiser weights in {path} (tried prefixes {WEIGHT_PREFIXES:?})")]
    NoWeights {
        /// The file.
        path: PathBuf,
    },
    /// A key under the chosen prefix is not in the rename table.
    #[error("unexpected key {key} in {path}")]
    UnknownKey {
        /// The file.
        path: PathBuf,
        /// The full key.
        key: String,
    },
    /// A parameter of the configured denoiser has no key in the checkpoint.
    #[error("{path} has no weight for {field} (configured denoiser: {config})")]
    Missing {
        /// The file.
        path: PathBuf,
        /// The denoiser field path.
        field: String,
        /// The configuration, as JSON.
        config: String,
    },
    /// A tensor has another shape than the configured denoiser expects.
    #[error("{key} in {path} has shape {got:?}, expected {expected:?}")]
    Shape {
        /// The file.
        path: PathBuf,
        /// The checkpoint key.
        key: String,
        /// Shape in the checkpoint.
        got: Vec<usize>,
        /// Shape the denoiser expects, in PyTorch layout.
        expected: Vec<usize>,
    },
    /// A tensor's data could not be read or converted to f32.
    #[error("cannot read tensor {key} of {path}: {message}")]
    Data {
        /// The file.
        path: PathBuf,
        /// The checkpoint key.
        key: String,
        /// What went wrong.
        message: String,
    },
    /// A stored constant (position table, diffusion buffer) differs from ours.
    #[error("{key} in {path} differs from the reference constant by {max_diff:e}")]
    Constant {
        /// The file.
        path: PathBuf,
        /// The checkpoint key.
        key: String,
        /// Largest (relative, for the schedule) difference.
        max_diff: f64,
    },
    /// The statistics file is not a valid `stats.json`.
    #[error("statistics {path}: {message}")]
    Stats {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The bundle could not be written.
    #[error(transparent)]
    Bundle(#[from] BundleError),
    /// The BPS file has no `obj` tensor of shape `[1, N, 3]`.
    #[error("{path} holds no BPS basis `obj` of shape [1, N, 3]: {message}")]
    Bps {
        /// The file.
        path: PathBuf,
        /// What was found instead.
        message: String,
    },
}

/// Largest difference, metres, between an imported basis and
/// [`BpsBasis::reference`] for it to count as the reference basis.
const REFERENCE_BASIS_TOLERANCE: f32 = 1e-6;

/// The inputs of `omomo import`.
#[derive(Debug, Clone)]
pub struct ImportPaths {
    /// Stage-1 trainer checkpoint (`pretrained_models/stage1/model.pt`).
    pub stage1: PathBuf,
    /// Stage-2 trainer checkpoint (`pretrained_models/stage2/model.pt`).
    pub stage2: PathBuf,
    /// `stats.json` converted by `tools/torch_reference/convert_stats.py`.
    pub stats: PathBuf,
    /// `manip/data/bps.pt`; `None` uses the seed-13 reference basis.
    pub bps: Option<PathBuf>,
}

/// What [`import_bundle`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct BundleImportReport {
    /// Stage-1 checkpoint report.
    pub stage1: ImportReport,
    /// Stage-2 checkpoint report.
    pub stage2: ImportReport,
    /// Whether the BPS file equals the reference (seed 13) basis, so the
    /// bundle stores a flag instead of the points.
    pub reference_basis: bool,
}

/// What an import found and did.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportReport {
    /// The prefix whose weights were loaded (`ema.ema_model.` for a release checkpoint).
    pub prefix: String,
    /// Parameters loaded.
    pub applied: usize,
    /// Constants checked against our recomputation (position table, schedule).
    pub checked: Vec<String>,
    /// Keys under the prefix that were deliberately skipped.
    pub ignored: Vec<String>,
}

/// `omomo import`: both reference checkpoints, the statistics and the BPS
/// basis into a bundle directory `out` with the reference configuration
/// (window 120, default overlap, DDIM-50 by default).
pub fn import_bundle(
    paths: &ImportPaths,
    id: &str,
    out: &Path,
    device: &Device,
) -> Result<BundleImportReport, ImportError> {
    let stage1_config = DenoiserConfig::reference_stage1();
    let stage2_config = DenoiserConfig::reference_stage2();
    let (stage1, stage1_report) = import_denoiser(&paths.stage1, &stage1_config, device)?;
    let (stage2, stage2_report) = import_denoiser(&paths.stage2, &stage2_config, device)?;
    let stats = import_stats(&paths.stats)?;
    let basis = match &paths.bps {
        Some(path) => import_bps_basis(path)?,
        None => BpsBasis::reference(),
    };
    let reference_basis = basis == BpsBasis::reference();
    let bundle = ModelBundle {
        id: id.to_string(),
        stage1_config,
        stage1,
        stage2_config,
        stage2,
        stats,
        basis,
        sampler: SamplerDefaults::default(),
        window_frames: REFERENCE_WINDOW_FRAMES,
        overlap_frames: DEFAULT_OVERLAP_FRAMES,
        schedule: Schedule::reference(),
        object_placement: REFERENCE_OBJECT_PLACEMENT,
        // The released weights were trained in the person's frame; the
        // object's axes are the best stand-in there is at synthesis time.
        canonical_heading: crate::canon::CanonHeading::ObjectAxes,
        packed: Default::default(),
    };
    bundle.save(out)?;
    Ok(BundleImportReport {
        stage1: stage1_report,
        stage2: stage2_report,
        reference_basis,
    })
}

/// Reads `stats.json` (the converted reference statistics).
pub fn import_stats(path: &Path) -> Result<JointStats, ImportError> {
    let stats_error = |message: String| ImportError::Stats {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|err| stats_error(err.to_string()))?;
    JointStats::from_json(&text).map_err(|err| stats_error(err.to_string()))
}

/// Reads the basis of `bps.pt`; a basis equal to [`BpsBasis::reference`]
/// (within 1e-6 m) is returned as exactly that basis.
pub fn import_bps_basis(path: &Path) -> Result<BpsBasis, ImportError> {
    let points: Vec<glam::Vec3> = import_bps_points(path)?
        .into_iter()
        .map(glam::Vec3::from_array)
        .collect();
    let reference = BpsBasis::reference();
    let matches_reference = points.len() == reference.len()
        && points
            .iter()
            .zip(reference.points())
            .all(|(a, b)| (*a - *b).abs().max_element() <= REFERENCE_BASIS_TOLERANCE);
    if matches_reference {
        return Ok(reference);
    }
    BpsBasis::from_points(points).map_err(|err| ImportError::Bps {
        path: path.to_path_buf(),
        message: err.to_string(),
    })
}

/// Reads one stage's denoiser from a reference checkpoint.
///
/// `config` says what the checkpoint must contain (`reference_stage1()` /
/// `reference_stage2()` for the release); every parameter must be present
/// with the right shape, and nothing unknown may be left over.
pub fn import_denoiser(
    path: &Path,
    config: &DenoiserConfig,
    device: &Device,
) -> Result<(Denoiser, ImportReport), ImportError> {
    let reader = PytorchReader::new(path).map_err(|source| ImportError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let tensors = reader.into_tensors();
    let prefix = WEIGHT_PREFIXES
        .iter()
        .find(|prefix| {
            tensors
                .keys()
                .filter_map(|key| key.strip_prefix(**prefix))
                .any(|rest| rename(rest).is_some())
        })
        .ok_or_else(|| ImportError::NoWeights {
            path: path.to_path_buf(),
        })?;

    let mut model = config.init(device);
    let expected = expected_shapes(&model);
    let schedule = Schedule::reference();
    let buffers: BTreeMap<&str, &[f64]> = schedule.named_buffers().into_iter().collect();
    let mut report = ImportReport {
        prefix: prefix.to_string(),
        applied: 0,
        checked: Vec::new(),
        ignored: Vec::new(),
    };
    let mut snapshots = Vec::new();
    let mut seen = BTreeSet::new();
    let mut keys: Vec<&String> = tensors.keys().collect();
    keys.sort();
    for key in keys {
        let Some(rest) = key.strip_prefix(*prefix) else {
            continue;
        };
        if prefix.is_empty() && WEIGHT_PREFIXES[..2].iter().any(|p| key.starts_with(p)) {
            continue;
        }
        let read = |key: &str| read_f32(path, key, &tensors[key]);
        if let Some((field, transform)) = rename(rest) {
            let Some(shape) = expected.get(&field) else {
                return Err(ImportError::UnknownKey {
                    path: path.to_path_buf(),
                    key: key.clone(),
                });
            };
            let (values, got) = read(key)?;
            let torch_shape = torch_shape(shape, transform);
            if got != torch_shape {
                return Err(ImportError::Shape {
                    path: path.to_path_buf(),
                    key: key.clone(),
                    got,
                    expected: torch_shape,
                });
            }
            let data = TensorData::new(apply_transform(values, &got, transform), shape.clone());
            snapshots.push(bridge::from_data(data, field.clone(), None));
            seen.insert(field);
        } else if rest == POSITION_TABLE_KEY {
            let (values, _) = read(key)?;
            let ours = model
                .position_table()
                .into_data()
                .try_into_vec::<f32>()
                .unwrap_or_default();
            check_constant(
                path,
                key,
                &values,
                ours.iter().map(|&v| f64::from(v)),
                false,
            )?;
            report.checked.push(key.clone());
        } else if let Some(reference) = buffers.get(rest) {
            let (values, _) = read(key)?;
            check_constant(path, key, &values, reference.iter().copied(), true)?;
            report.checked.push(key.clone());
        } else if IGNORED_BUFFERS.contains(&rest) {
            report.ignored.push(key.clone());
        } else {
            return Err(ImportError::UnknownKey {
                path: path.to_path_buf(),
                key: key.clone(),
            });
        }
    }
    if let Some(field) = expected.keys().find(|field| !seen.contains(*field)) {
        return Err(ImportError::Missing {
            path: path.to_path_buf(),
            field: field.clone(),
            config: serde_json::to_string(config).unwrap_or_default(),
        });
    }
    let result = model.apply(snapshots, None, None, false);
    if !result.errors.is_empty() || !result.missing.is_empty() || !result.unused.is_empty() {
        return Err(ImportError::Data {
            path: path.to_path_buf(),
            key: String::from("(apply)"),
            message: format!(
                "errors {:?}, missing {:?}, unused {:?}",
                result.errors, result.missing, result.unused
            ),
        });
    }
    report.applied = result.applied.len();
    Ok((model, report))
}

/// Reads the BPS basis points from `bps.pt` (`{'obj': FloatTensor[1, N, 3]}`).
pub fn import_bps_points(path: &Path) -> Result<Vec<[f32; 3]>, ImportError> {
    let reader = PytorchReader::new(path).map_err(|source| ImportError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let tensor = reader.get("obj").ok_or_else(|| ImportError::Bps {
        path: path.to_path_buf(),
        message: format!("keys {:?}", reader.keys()),
    })?;
    let (values, shape) = read_f32(path, "obj", tensor)?;
    if shape.len() != 3 || shape[0] != 1 || shape[2] != 3 {
        return Err(ImportError::Bps {
            path: path.to_path_buf(),
            message: format!("shape {shape:?}"),
        });
    }
    Ok(values.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect())
}

/// The denoiser field for a reference key (after the prefix), if the table has one.
pub fn rename(reference_key: &str) -> Option<(String, Transform)> {
    RENAME_TABLE
        .iter()
        .find_map(|&(from, to, transform)| match from.split_once("{i}") {
            None => (from == reference_key).then(|| (to.to_string(), transform)),
            Some((head, tail)) => {
                let index = reference_key.strip_prefix(head)?.strip_suffix(tail)?;
                if index.is_empty() || !index.bytes().all(|b| b.is_ascii_digit()) {
                    return None;
                }
                Some((to.replace("{i}", index), transform))
            }
        })
}

/// Burn-layout shape of every parameter of `model`, by field path.
fn expected_shapes(model: &Denoiser) -> BTreeMap<String, Vec<usize>> {
    model
        .collect(None, None, false)
        .into_iter()
        .map(|tensor| (tensor.name.clone(), tensor.shape.to_vec()))
        .collect()
}

/// The PyTorch shape that becomes burn `shape` under `transform`.
fn torch_shape(shape: &[usize], transform: Transform) -> Vec<usize> {
    match (transform, shape) {
        (Transform::Transpose, [d_in, d_out]) => vec![*d_out, *d_in],
        (Transform::SqueezeTranspose, [d_in, d_out]) => vec![*d_out, *d_in, 1],
        _ => shape.to_vec(),
    }
}

/// Reorders row-major `values` of PyTorch shape `shape` into burn layout.
fn apply_transform(values: Vec<f32>, shape: &[usize], transform: Transform) -> Vec<f32> {
    match transform {
        Transform::Copy => values,
        Transform::Transpose | Transform::SqueezeTranspose => {
            let (d_out, d_in) = (shape[0], shape[1]);
            let mut out = vec![0f32; values.len()];
            for o in 0..d_out {
                for i in 0..d_in {
                    out[i * d_out + o] = values[o * d_in + i];
                }
            }
            out
        }
    }
}

/// A checkpoint tensor as row-major f32 values and its shape.
fn read_f32(
    path: &Path,
    key: &str,
    tensor: &burn::store::pytorch_reader::Tensor,
) -> Result<(Vec<f32>, Vec<usize>), ImportError> {
    let shape = tensor.shape().to_vec();
    let data = bridge::into_data(bridge::from_pytorch(tensor.clone())).map_err(|err| {
        ImportError::Data {
            path: path.to_path_buf(),
            key: key.to_string(),
            message: err.to_string(),
        }
    })?;
    let values = data
        .convert::<f32>()
        .try_into_vec::<f32>()
        .map_err(|err| ImportError::Data {
            path: path.to_path_buf(),
            key: key.to_string(),
            message: format!("{err:?}"),
        })?;
    Ok((values, shape))
}

/// Errors unless `stored` equals `reference` within [`CONSTANT_TOLERANCE`].
fn check_constant(
    path: &Path,
    key: &str,
    stored: &[f32],
    reference: impl ExactSizeIterator<Item = f64>,
    relative: bool,
) -> Result<(), ImportError> {
    let mismatch = |max_diff| ImportError::Constant {
        path: path.to_path_buf(),
        key: key.to_string(),
        max_diff,
    };
    if reference.len() != stored.len() {
        return Err(mismatch(f64::INFINITY));
    }
    let max_diff = stored
        .iter()
        .zip(reference)
        .map(|(&s, r)| {
            let diff = (f64::from(s) - r).abs();
            if relative {
                diff / r.abs().max(1.0)
            } else {
                diff
            }
        })
        .fold(0.0f64, f64::max);
    if max_diff.is_nan() || max_diff > CONSTANT_TOLERANCE {
        return Err(mismatch(max_diff));
    }
    Ok(())
}
