//! Datasets on disk: a folder with `manifest.json` (versioned schema below)
//! and one omomo-motion JSON file per sequence (`motion-format`'s format,
//! holding the person, the contact labels and the object with its mesh).
//!
//! ```text
//! DIR/manifest.json          {"format": "omomo-hoi-dataset", "version": 1, "sequences": [...]}
//! DIR/sequences/000042.json  omomo-motion v1
//! ```

use std::fs;
use std::path::{Path, PathBuf};

use capture_format::{ObjectMesh, ObjectTrack, RigidPose, TrackSegment};
use glam::{DQuat, DVec3};
use motion_format::HumanMotion;
use serde::{Deserialize, Serialize};

use super::DataError;
use super::generate::InteractionSequence;
use super::objects::ObjectKind;
use super::split::{Split, SplitConfig};
use super::verbs::Verb;

/// `format` field of a manifest.
pub const MANIFEST_FORMAT: &str = "omomo-hoi-dataset";
/// Manifest schema version written and read.
pub const MANIFEST_VERSION: u32 = 1;

#[derive(Debug, Serialize, Deserialize)]
struct ManifestV1 {
    format: String,
    version: u32,
    /// Free-form provenance (generator settings, mocap clips).
    provenance: serde_json::Value,
    sequences: Vec<SequenceEntryV1>,
}

#[derive(Debug, Serialize, Deserialize)]
struct SequenceEntryV1 {
    file: String,
    seed: u64,
    kind: String,
    verb: String,
    height_m: f32,
    split: String,
    frames: usize,
}

/// One sequence loaded from disk.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredSequence {
    /// Generator seed.
    pub seed: u64,
    /// Object family.
    pub kind: ObjectKind,
    /// Interaction.
    pub verb: Verb,
    /// Split it belongs to.
    pub split: Split,
    /// The object mesh (object frame).
    pub mesh: ObjectMesh,
    /// The object poses.
    pub track: ObjectTrack,
    /// The person (with contacts and the object animation).
    pub motion: HumanMotion,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DataError + '_ {
    move |source| DataError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `sequences` into `dir` (created if needed), assigning splits with
/// `splits`. `provenance` is stored verbatim in the manifest.
pub fn save_dataset(
    dir: &Path,
    sequences: &[InteractionSequence],
    splits: &SplitConfig,
    provenance: serde_json::Value,
) -> Result<(), DataError> {
    let seq_dir = dir.join("sequences");
    fs::create_dir_all(&seq_dir).map_err(io(&seq_dir))?;
    let mut entries = Vec::with_capacity(sequences.len());
    for (i, s) in sequences.iter().enumerate() {
        let file = format!("sequences/{i:06}.json");
        let path = dir.join(&file);
        let mut bytes = Vec::new();
        motion_format::write_json(&s.motion, &mut bytes).map_err(|source| DataError::Mocap {
            path: path.clone(),
            source,
        })?;
        fs::write(&path, bytes).map_err(io(&path))?;
        entries.push(SequenceEntryV1 {
            file,
            seed: s.spec.seed,
            kind: s.spec.kind.name().into(),
            verb: s.spec.verb.name().into(),
            height_m: s.spec.height_m,
            split: splits.split_of(s.spec.seed, s.spec.kind).name().into(),
            frames: s.motion.frame_count(),
        });
    }
    let manifest = ManifestV1 {
        format: MANIFEST_FORMAT.into(),
        version: MANIFEST_VERSION,
        provenance,
        sequences: entries,
    };
    let path = dir.join("manifest.json");
    let json = serde_json::to_vec_pretty(&manifest).map_err(|source| DataError::Json {
        path: path.clone(),
        source,
    })?;
    fs::write(&path, json).map_err(io(&path))
}

/// Loads every sequence of the dataset in `dir` whose split is in `splits`
/// (all when empty).
pub fn load_dataset(dir: &Path, splits: &[Split]) -> Result<Vec<StoredSequence>, DataError> {
    let path = dir.join("manifest.json");
    let bytes = fs::read(&path).map_err(io(&path))?;
    let manifest: ManifestV1 =
        serde_json::from_slice(&bytes).map_err(|source| DataError::Json {
            path: path.clone(),
            source,
        })?;
    if manifest.format != MANIFEST_FORMAT || manifest.version != MANIFEST_VERSION {
        return Err(DataError::Schema {
            path,
            expected: format!("{MANIFEST_FORMAT} v{MANIFEST_VERSION}"),
            found: format!("{} v{}", manifest.format, manifest.version),
        });
    }
    let mut out = Vec::new();
    for e in manifest.sequences {
        let bad = |what: &str, value: &str| DataError::Schema {
            path: path.clone(),
            expected: what.to_string(),
            found: value.to_string(),
        };
        let split = Split::from_name(&e.split).ok_or_else(|| bad("a split name", &e.split))?;
        if !splits.is_empty() && !splits.contains(&split) {
            continue;
        }
        let kind = ObjectKind::from_name(&e.kind).ok_or_else(|| bad("an object kind", &e.kind))?;
        let verb = Verb::from_name(&e.verb).ok_or_else(|| bad("a verb", &e.verb))?;
        if e.file.contains("..") {
            return Err(bad("a file inside the dataset folder", &e.file));
        }
        let seq_path: PathBuf = dir.join(&e.file);
        let bytes = fs::read(&seq_path).map_err(io(&seq_path))?;
        let motion = motion_format::read_json(&bytes).map_err(|source| DataError::Mocap {
            path: seq_path.clone(),
            source,
        })?;
        let object = motion.object.as_ref().ok_or_else(|| DataError::Schema {
            path: seq_path.clone(),
            expected: "a motion with an object".into(),
            found: "no object".into(),
        })?;
        let mesh = ObjectMesh {
            vertices: object.vertices.clone(),
            faces: object.faces.clone(),
        };
        let poses = object
            .rotations
            .iter()
            .zip(&object.translations)
            .map(|(q, t)| {
                RigidPose::new(
                    DQuat::from_xyzw(q.x as f64, q.y as f64, q.z as f64, q.w as f64).normalize(),
                    DVec3::new(t.x as f64, t.y as f64, t.z as f64),
                )
            })
            .collect();
        let track = ObjectTrack {
            fps: motion.fps as f64,
            segments: vec![TrackSegment {
                start_time_s: 0.0,
                poses,
            }],
        };
        out.push(StoredSequence {
            seed: e.seed,
            kind,
            verb,
            split,
            mesh,
            track,
            motion,
        });
    }
    Ok(out)
}
