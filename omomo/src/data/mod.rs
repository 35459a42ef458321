//! Training data for the default model: a seeded, deterministic generator
//! of paired human–object interactions (object mesh + object track + a
//! joints24 person + per-frame contact labels at 30 fps), and dataset
//! splits and files.
//!
//! Why procedural: the OMOMO capture data (and SMPL-X) cannot be shipped, so
//! the default model is trained on interactions synthesised from real,
//! permissively licensed mocap gait (CMU, retargeted in [`mocap`], matched
//! along planned paths in [`gait`]) plus parametric objects ([`objects`]),
//! scripted interactions ([`verbs`], [`plan`]) and IK ([`animate`]).
//!
//! Data flow: [`generate::Generator`] (mocap database) × [`generate::SequenceSpec`]
//! (seed, object kind, verb, stature) → [`generate::InteractionSequence`];
//! [`store`] writes and reads dataset folders; [`split`] assigns
//! train / validation / test / unseen-object.
//!
//! Invariant: a sequence is a pure function of its spec, and a spec of its
//! index and the base seed, so a larger dataset starts with the smaller one
//! bit for bit; the shape-augmentation sequences (`--augment`) come after the
//! others and are always training data. A model fine-tuned on an augmented
//! set is therefore scored on exactly the windows of the plain one.

pub mod animate;
pub mod gait;
pub mod generate;
pub mod kin;
pub mod mesh_build;
pub mod mocap;
pub mod objects;
pub mod pcg;
pub mod plan;
pub mod split;
pub mod store;
pub mod verbs;

use std::path::PathBuf;

pub use generate::{Generator, GeneratorConfig, InteractionSequence, SequenceSpec};
pub use objects::{ObjectKind, ObjectModel};
pub use split::{Split, SplitConfig};
pub use verbs::Verb;

/// Everything that can go wrong while generating, loading or saving data.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DataError {
    /// A mocap clip lacks a joint the retargeter needs.
    #[error("mocap clip {clip}: no joint for {role} (looked for {candidates})")]
    MocapJointMissing {
        /// Clip name.
        clip: String,
        /// What the joint is for.
        role: &'static str,
        /// Names that were tried.
        candidates: String,
    },
    /// A mocap clip cannot be retargeted.
    #[error("mocap clip {clip}: {reason}")]
    MocapDegenerate {
        /// Clip name.
        clip: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// A motion file (BVH, omomo-motion JSON) could not be read or written.
    #[error("{}: {source}", path.display())]
    Mocap {
        /// The file.
        path: PathBuf,
        /// The format error.
        #[source]
        source: motion_format::MotionError,
    },
    /// Building a motion failed (non-finite values, length mismatch).
    #[error("generated motion is invalid: {0}")]
    Motion(#[from] motion_format::MotionError),
    /// No usable mocap frames (every clip filtered out or too short).
    #[error("no usable mocap frames for the gait database")]
    NoMocap,
    /// A script produced no frames.
    #[error("the interaction plan has no frames")]
    EmptyPlan,
    /// File system error.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A JSON file could not be parsed or written.
    #[error("{}: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The serde error (with line and column).
        #[source]
        source: serde_json::Error,
    },
    /// A file is valid JSON but not what was expected.
    #[error("{}: expected {expected}, found {found}", path.display())]
    Schema {
        /// The file.
        path: PathBuf,
        /// What was expected.
        expected: String,
        /// What was there.
        found: String,
    },
    /// A generator setting is out of range.
    #[error("invalid generator setting {field}: {reason}")]
    InvalidConfig {
        /// The field.
        field: &'static str,
        /// Why.
        reason: String,
    },
}
