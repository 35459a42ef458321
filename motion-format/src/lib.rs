//! The human side of omomo's data: the joints24 [`Skeleton`], forward
//! kinematics, [`HumanMotion`], and the files people open it in (JSON, GLB,
//! BVH, AMASS-style npz).
//!
//! `omomo` produces [`HumanMotion`]; the server and the command line write it
//! out with this crate. This is a leaf format crate: it depends on no other
//! workspace crate and knows nothing of models, tensors or HTTP. The moving
//! object is described here only as plain [`ObjectAnimation`] data so that the
//! exporters can put it in the same file.
//!
//! Frame: metres, right-handed, **z up, floor at z = 0** (the internal frame);
//! the rest pose has x to the body's left and the body facing −y (see
//! [`skeleton`]). Exporters convert to y up only where the format demands it
//! (glTF, BVH).
//!
//! ```
//! use motion_format::{HumanMotion, Skeleton, ROTATED_JOINT_COUNT};
//! use glam::{Quat, Vec3};
//!
//! // Two frames of a body standing in the rest pose, then raising its left knee.
//! let mut bent = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
//! bent[1] = Quat::from_rotation_x(-1.0); // left hip flexes forward
//! bent[4] = Quat::from_rotation_x(1.2); // left knee bends
//! let root = Vec3::new(0.0, 0.0, 0.95);
//! let motion = HumanMotion::from_local(
//!     30.0,
//!     Skeleton::default_body(),
//!     vec![root, root],
//!     vec![[Quat::IDENTITY; ROTATED_JOINT_COUNT], bent],
//! )?;
//! assert!(motion.joint_positions[1][4].z > motion.joint_positions[0][4].z);
//!
//! let mut json = Vec::new();
//! motion_format::write_json(&motion, &mut json)?;
//! let back = motion_format::read_json(&json)?;
//! assert_eq!(back.frame_count(), 2);
//! # Ok::<(), motion_format::MotionError>(())
//! ```
#![deny(missing_docs)]

pub mod body_mesh;
pub mod bvh;
pub mod error;
pub mod glb;
pub mod json;
pub mod motion;
pub mod npz;
pub mod rotation;
pub mod skeleton;
pub mod synthetic;

pub use body_mesh::BodyMesh;
pub use bvh::{BvhClip, BvhJoint, read_bvh, write_bvh};
pub use error::MotionError;
pub use glb::write_glb;
pub use json::{read_json, read_jsonl, write_json, write_jsonl};
pub use motion::{HandContact, HumanMotion, MotionMetadata, ObjectAnimation};
pub use npz::write_npz;
pub use skeleton::{JOINT_COUNT, JOINT_NAMES, PARENTS, ROTATED_JOINT_COUNT, Skeleton};
