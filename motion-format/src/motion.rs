//! [`HumanMotion`]: what synthesis produces and every exporter consumes.

use glam::{Quat, Vec3};

use crate::skeleton::{JOINT_COUNT, ROTATED_JOINT_COUNT, Skeleton};

/// Per-frame hand-object contact labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HandContact {
    /// The left palm touches the object.
    pub left: bool,
    /// The right palm touches the object.
    pub right: bool,
}

/// Where a motion came from, echoed into every file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MotionMetadata {
    /// Model bundle id (e.g. `omomo-default-v1`).
    pub model_id: String,
    /// Index of this sample among the samples of one request.
    pub sample_index: u32,
    /// The synthesis options as given (sampler, steps, seed, contact mode…).
    pub options: serde_json::Value,
}

/// The moving object, as plain data for exporters.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectAnimation {
    /// Object name for the file (node name in GLB).
    pub name: String,
    /// Object-to-world rotation per frame (internal z-up frame).
    pub rotations: Vec<Quat>,
    /// Object-to-world translation per frame, metres.
    pub translations: Vec<Vec3>,
    /// Mesh vertices in the object frame, metres.
    pub vertices: Vec<Vec3>,
    /// Triangles.
    pub faces: Vec<[u32; 3]>,
}

/// A synthesized (or loaded) human motion at a fixed frame rate, internal
/// z-up frame.
///
/// Invariant: every per-frame vector has the same length, [`Self::frame_count`].
#[derive(Debug, Clone, PartialEq)]
pub struct HumanMotion {
    /// Frames per second.
    pub fps: f32,
    /// The body the motion is expressed on.
    pub skeleton: Skeleton,
    /// World joint positions per frame.
    pub joint_positions: Vec<[Vec3; JOINT_COUNT]>,
    /// Global (world) joint rotations per frame.
    pub global_rotations: Vec<[Quat; ROTATED_JOINT_COUNT]>,
    /// Local joint rotations (relative to the parent) per frame; the root's is
    /// its global rotation.
    pub local_rotations: Vec<[Quat; ROTATED_JOINT_COUNT]>,
    /// Root (pelvis) world position per frame.
    pub root_translation: Vec<Vec3>,
    /// Contact labels per frame.
    pub contacts: Vec<HandContact>,
    /// The object moved, when known.
    pub object: Option<ObjectAnimation>,
    /// Provenance.
    pub metadata: MotionMetadata,
}

impl HumanMotion {
    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.joint_positions.len()
    }
}
