//! [`ModelBundle`]: everything synthesis needs, as one directory.
//!
//! ```text
//! BUNDLE/
//!   config.json          BundleConfigFile: id, both DenoiserConfigs, sampler
//!                        defaults, window and overlap, BPS basis source
//!   stage1.safetensors   stage-1 denoiser weights (burn layout)
//!   stage2.safetensors   stage-2 denoiser weights (burn layout)
//!   stats.json           JointStatsFile: min–max of the 72 joint coordinates
//!   bps.json             BpsFile, only when the basis is not the reference one
//! ```
//!
//! The model configs are saved next to the weights and read from there,
//! never re-entered as flags. Weights go through `burn::store`'s
//! safetensors store with burn's own field paths, so a bundle written by
//! [`ModelBundle::save`] (after [`crate::import`] or training) loads without
//! any rename. The reference BPS basis is reproducible (numpy seed 13,
//! [`BpsBasis::reference`]), so a bundle that uses it stores a flag instead
//! of the points.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};
use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::bps::BpsBasis;
use crate::canon::CanonHeading;
use crate::denoiser::{Denoiser, DenoiserConfig, PackedDenoiser};
use crate::normalize::{JointStats, JointStatsFile};
use crate::pipeline::Stage1Pick;
use crate::sampler::SamplerKind;
use crate::schedule::Schedule;

/// `format` field of `config.json`.
pub const BUNDLE_FORMAT: &str = "omomo-bundle";
/// `format` field of `bps.json`.
pub const BPS_FORMAT: &str = "omomo-bps-basis";
/// Version of `config.json` and `bps.json` (`stats.json` carries
/// [`crate::normalize::STATS_SCHEMA`]).
pub const SCHEMA_VERSION: u32 = 1;
/// Frames per window of the released models (`--window=120`).
pub const REFERENCE_WINDOW_FRAMES: usize = 120;
/// Object placement for the released weights: half a metre in front of a
/// person at the origin facing −y ([`crate::canon`]).
pub const REFERENCE_OBJECT_PLACEMENT: Vec2 = Vec2::new(0.0, -0.5);
/// Default overlap between consecutive windows of a long capture (1 s at 30 fps).
pub const DEFAULT_OVERLAP_FRAMES: usize = 30;

const CONFIG_FILE: &str = "config.json";
const STAGE1_FILE: &str = "stage1.safetensors";
const STAGE2_FILE: &str = "stage2.safetensors";
const STATS_FILE: &str = "stats.json";
const BPS_FILE: &str = "bps.json";

/// Errors of loading or saving a bundle.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BundleError {
    /// A file could not be read or written.
    #[error("cannot access {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A JSON file does not match its schema.
    #[error("{path} is not a valid {what}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// Which schema (`bundle config`, `joint stats`, `bps basis`).
        what: &'static str,
        /// The parser's error, with line and column.
        #[source]
        source: serde_json::Error,
    },
    /// A JSON file has another `format` or `version` than this build reads.
    #[error(
        "{path} has format {format:?} version {version}, expected {expected:?} version {SCHEMA_VERSION}"
    )]
    Version {
        /// The file.
        path: PathBuf,
        /// Its `format`.
        format: String,
        /// Its `version`.
        version: u32,
        /// The expected `format`.
        expected: &'static str,
    },
    /// A weights file could not be read or written.
    #[error("weights {path}: {message}")]
    Weights {
        /// The file.
        path: PathBuf,
        /// The store's error.
        message: String,
    },
    /// The weights do not fit the configured denoiser.
    #[error("weights {path} do not match the config: missing {missing:?}, unused {unused:?}")]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// Parameters of the config that the file lacks.
        missing: Vec<String>,
        /// Tensors of the file that the config has no place for.
        unused: Vec<String>,
    },
    /// A value is out of range (statistics, basis, window sizes).
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// Sampler defaults of a bundle, used when a request does not say.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplerDefaults {
    /// The sampler.
    pub kind: SamplerKind,
    /// η of DDIM (0 = deterministic).
    pub ddim_eta: f64,
    /// Stage-1 candidates per sample
    /// ([`crate::pipeline::SynthesisOptions::stage1_candidates`]).
    pub stage1_candidates: usize,
    /// How they are combined ([`Stage1Pick`]).
    pub stage1_pick: Stage1Pick,
}

impl Default for SamplerDefaults {
    /// DDIM-50 with η = 0: the reference's DDPM-1000 costs 20× more; one
    /// stage-1 draw per sample, as the reference.
    fn default() -> Self {
        Self {
            kind: SamplerKind::Ddim { steps: 50 },
            ddim_eta: 0.0,
            stage1_candidates: 1,
            stage1_pick: Stage1Pick::HoldCost,
        }
    }
}

/// A loaded model bundle: both denoisers on a device, the statistics, the
/// BPS basis and the synthesis settings.
#[derive(Debug)]
pub struct ModelBundle {
    /// Identifier echoed into every motion (`omomo-default-v3`).
    pub id: String,
    /// Stage-1 configuration.
    pub stage1_config: DenoiserConfig,
    /// Stage-1 network (palms from object motion).
    pub stage1: Denoiser,
    /// Stage-2 configuration.
    pub stage2_config: DenoiserConfig,
    /// Stage-2 network (full body from palms).
    pub stage2: Denoiser,
    /// Normalisation of the 72 joint coordinates.
    pub stats: JointStats,
    /// The BPS basis the stage-1 model was trained with.
    pub basis: BpsBasis,
    /// Sampler defaults.
    pub sampler: SamplerDefaults,
    /// Frames per window.
    pub window_frames: usize,
    /// Frames shared by consecutive windows of a long capture.
    pub overlap_frames: usize,
    /// The diffusion schedule (cosine, `diffusion_steps`).
    pub schedule: Schedule,
    /// Where each window's canonical frame puts the object's first-frame
    /// centroid on the floor, metres ([`crate::canon::CanonFrame::from_object_placed`]):
    /// `(0, 0)` for models trained by this project, [`REFERENCE_OBJECT_PLACEMENT`]
    /// for the released weights, which were trained in the human's frame.
    pub object_placement: Vec2,
    /// Which direction of each window becomes canonical +x
    /// ([`CanonHeading`]); the rule stage 1 was trained with.
    pub canonical_heading: CanonHeading,
    /// Both stages packed for sampling ([`PackedDenoiser`]), built on first
    /// use; `None` if a tensor could not be read (sampling then runs the
    /// burn modules).
    pub packed: OnceLock<Option<[PackedDenoiser; 2]>>,
}

/// `config.json`, version 1.
#[derive(Debug, Serialize, Deserialize)]
pub struct BundleConfigFile {
    /// Always [`BUNDLE_FORMAT`].
    pub format: String,
    /// Always [`SCHEMA_VERSION`].
    pub version: u32,
    /// Bundle identifier.
    pub id: String,
    /// Stage-1 denoiser.
    pub stage1: DenoiserConfig,
    /// Stage-2 denoiser.
    pub stage2: DenoiserConfig,
    /// `"ddpm"` or `"ddim"`.
    pub sampler: String,
    /// DDIM steps (used when `sampler` is `"ddim"`).
    pub ddim_steps: usize,
    /// DDIM η.
    pub ddim_eta: f64,
    /// Cosine-schedule steps the models were trained with.
    pub diffusion_steps: usize,
    /// Frames per window.
    pub window_frames: usize,
    /// Overlap between windows.
    pub overlap_frames: usize,
    /// `"reference"`: the seed-13 basis; `"file"`: `bps.json`.
    pub bps_basis: String,
    /// Canonical floor position of the object's first-frame centroid.
    #[serde(default)]
    pub object_placement_xy: [f32; 2],
    /// Stage-1 candidates per sample (1 when missing).
    #[serde(default = "one")]
    pub stage1_candidates: usize,
    /// `"hold_cost"` (also for files without the key) or `"mean"`
    /// ([`Stage1Pick`]).
    #[serde(default)]
    pub stage1_pick: Stage1Pick,
    /// `"object_axes"` (the default, also for files without the key) or
    /// `"travel"` ([`CanonHeading`]).
    #[serde(default)]
    pub canonical_heading: CanonHeading,
}

fn one() -> usize {
    1
}

/// `bps.json`, version 1.
#[derive(Debug, Serialize, Deserialize)]
pub struct BpsFile {
    /// Always [`BPS_FORMAT`].
    pub format: String,
    /// Always [`SCHEMA_VERSION`].
    pub version: u32,
    /// Basis points, metres.
    pub points: Vec<[f32; 3]>,
}

impl ModelBundle {
    /// The packed stage 1 and stage 2 for sampling, packed on first call.
    pub fn packed(&self) -> Option<&[PackedDenoiser; 2]> {
        self.packed
            .get_or_init(|| {
                let pack = |model, config: &DenoiserConfig| {
                    PackedDenoiser::new(model, config.layer_norm_eps)
                        .map_err(|err| tracing::warn!(%err, "sampling falls back to burn"))
                        .ok()
                };
                Some([
                    pack(&self.stage1, &self.stage1_config)?,
                    pack(&self.stage2, &self.stage2_config)?,
                ])
            })
            .as_ref()
    }

    /// Loads a bundle directory onto `device`.
    pub fn load(dir: &Path, device: &Device) -> Result<Self, BundleError> {
        let config_path = dir.join(CONFIG_FILE);
        let config: BundleConfigFile = read_json(&config_path, "bundle config")?;
        check_version(&config_path, &config.format, config.version, BUNDLE_FORMAT)?;
        let kind = match config.sampler.as_str() {
            "ddpm" => SamplerKind::Ddpm,
            "ddim" => SamplerKind::Ddim {
                steps: config.ddim_steps,
            },
            other => {
                return Err(BundleError::Invalid {
                    path: config_path,
                    message: format!("unknown sampler {other:?}, expected \"ddpm\" or \"ddim\""),
                });
            }
        };
        if config.window_frames == 0
            || config.overlap_frames >= config.window_frames
            || config.window_frames + 1 > config.stage1.max_timesteps
            || config.window_frames + 1 > config.stage2.max_timesteps
        {
            return Err(BundleError::Invalid {
                path: config_path,
                message: format!(
                    "window {} / overlap {} do not fit the models (max_timesteps {} and {})",
                    config.window_frames,
                    config.overlap_frames,
                    config.stage1.max_timesteps,
                    config.stage2.max_timesteps
                ),
            });
        }
        let stats_path = dir.join(STATS_FILE);
        let stats_text =
            std::fs::read_to_string(&stats_path).map_err(|source| BundleError::Io {
                path: stats_path.clone(),
                source,
            })?;
        let stats = JointStats::from_json(&stats_text).map_err(|err| BundleError::Invalid {
            path: stats_path,
            message: err.to_string(),
        })?;
        let basis = match config.bps_basis.as_str() {
            "reference" => BpsBasis::reference(),
            "file" => {
                let path = dir.join(BPS_FILE);
                let file: BpsFile = read_json(&path, "bps basis")?;
                check_version(&path, &file.format, file.version, BPS_FORMAT)?;
                let points = file.points.iter().map(|p| Vec3::from_array(*p)).collect();
                BpsBasis::from_points(points).map_err(|err| BundleError::Invalid {
                    path,
                    message: err.to_string(),
                })?
            }
            other => {
                return Err(BundleError::Invalid {
                    path: config_path,
                    message: format!(
                        "unknown bps_basis {other:?}, expected \"reference\" or \"file\""
                    ),
                });
            }
        };
        let stage1 = load_weights(&dir.join(STAGE1_FILE), &config.stage1, device)?;
        let stage2 = load_weights(&dir.join(STAGE2_FILE), &config.stage2, device)?;
        Ok(Self {
            id: config.id,
            stage1_config: config.stage1,
            stage1,
            stage2_config: config.stage2,
            stage2,
            stats,
            basis,
            sampler: SamplerDefaults {
                kind,
                ddim_eta: config.ddim_eta,
                stage1_candidates: config.stage1_candidates.max(1),
                stage1_pick: config.stage1_pick,
            },
            window_frames: config.window_frames,
            overlap_frames: config.overlap_frames,
            schedule: Schedule::cosine(config.diffusion_steps),
            object_placement: Vec2::from_array(config.object_placement_xy),
            canonical_heading: config.canonical_heading,
            packed: OnceLock::new(),
        })
    }

    /// Writes the bundle into `dir` (created if missing; files replaced).
    pub fn save(&self, dir: &Path) -> Result<(), BundleError> {
        std::fs::create_dir_all(dir).map_err(|source| BundleError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let reference = self.basis == BpsBasis::reference();
        let (sampler, ddim_steps) = match self.sampler.kind {
            SamplerKind::Ddpm => ("ddpm", 50),
            SamplerKind::Ddim { steps } => ("ddim", steps),
        };
        let config = BundleConfigFile {
            format: BUNDLE_FORMAT.to_string(),
            version: SCHEMA_VERSION,
            id: self.id.clone(),
            stage1: self.stage1_config.clone(),
            stage2: self.stage2_config.clone(),
            sampler: sampler.to_string(),
            ddim_steps,
            ddim_eta: self.sampler.ddim_eta,
            diffusion_steps: self.schedule.steps(),
            window_frames: self.window_frames,
            overlap_frames: self.overlap_frames,
            bps_basis: if reference { "reference" } else { "file" }.to_string(),
            object_placement_xy: self.object_placement.to_array(),
            stage1_candidates: self.sampler.stage1_candidates,
            stage1_pick: self.sampler.stage1_pick,
            canonical_heading: self.canonical_heading,
        };
        write_json(&dir.join(CONFIG_FILE), &config)?;
        write_json(&dir.join(STATS_FILE), &self.stats.to_file())?;
        if !reference {
            let points = self.basis.points().iter().map(|p| p.to_array()).collect();
            let file = BpsFile {
                format: BPS_FORMAT.to_string(),
                version: SCHEMA_VERSION,
                points,
            };
            write_json(&dir.join(BPS_FILE), &file)?;
        }
        save_weights(&dir.join(STAGE1_FILE), &self.stage1)?;
        save_weights(&dir.join(STAGE2_FILE), &self.stage2)
    }
}

/// `stats.json`'s schema: the statistics' own file type.
pub type StatsFile = JointStatsFile;

/// The statistics as `stats.json` holds them.
pub fn stats_to_file(stats: &JointStats) -> StatsFile {
    stats.to_file()
}

/// Checks and converts a parsed `stats.json`; errors name `path`.
pub fn stats_from_file(path: &Path, file: &StatsFile) -> Result<JointStats, BundleError> {
    JointStats::from_file(file).map_err(|err| BundleError::Invalid {
        path: path.to_path_buf(),
        message: err.to_string(),
    })
}

fn read_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    what: &'static str,
) -> Result<T, BundleError> {
    let text = std::fs::read_to_string(path).map_err(|source| BundleError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| BundleError::Json {
        path: path.to_path_buf(),
        what,
        source,
    })
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), BundleError> {
    let text = serde_json::to_string_pretty(value).map_err(|source| BundleError::Json {
        path: path.to_path_buf(),
        what: "json output",
        source,
    })?;
    std::fs::write(path, text).map_err(|source| BundleError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn check_version(
    path: &Path,
    format: &str,
    version: u32,
    expected: &'static str,
) -> Result<(), BundleError> {
    if format == expected && version == SCHEMA_VERSION {
        Ok(())
    } else {
        Err(BundleError::Version {
            path: path.to_path_buf(),
            format: format.to_string(),
            version,
            expected,
        })
    }
}

fn load_weights(
    path: &Path,
    config: &DenoiserConfig,
    device: &Device,
) -> Result<Denoiser, BundleError> {
    load_weights_into(config.init(device), path)
}

/// Loads a stage's `.safetensors` into `model`; every parameter must be
/// there and nothing else (also the start of a fine-tuning run).
pub(crate) fn load_weights_into(mut model: Denoiser, path: &Path) -> Result<Denoiser, BundleError> {
    if !path.is_file() {
        return Err(BundleError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        });
    }
    let mut store = SafetensorsStore::from_file(path);
    let result = model
        .load_from(&mut store)
        .map_err(|err| BundleError::Weights {
            path: path.to_path_buf(),
            message: err.to_string(),
        })?;
    if !result.missing.is_empty() || !result.unused.is_empty() || !result.errors.is_empty() {
        return Err(BundleError::Mismatch {
            path: path.to_path_buf(),
            missing: result.missing.into_iter().map(|(name, _)| name).collect(),
            unused: result.unused,
        });
    }
    Ok(model)
}

fn save_weights(path: &Path, model: &Denoiser) -> Result<(), BundleError> {
    let mut store = SafetensorsStore::from_file(path).overwrite(true);
    model
        .save_into(&mut store)
        .map_err(|err| BundleError::Weights {
            path: path.to_path_buf(),
            message: err.to_string(),
        })
}
