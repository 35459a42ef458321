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
//! exporters convert to y-up only where the format demands it (glTF, BVH).

pub mod motion;
pub mod skeleton;

pub use motion::{HandContact, HumanMotion, MotionMetadata, ObjectAnimation};
pub use skeleton::{JOINT_COUNT, JOINT_NAMES, PARENTS, ROTATED_JOINT_COUNT, Skeleton};
