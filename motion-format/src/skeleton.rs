//! The reference "joints24" skeleton: 22 SMPL body joints plus the two palm
//! joints (SMPL-X left/right middle1), which are rigid leaves of the wrists.

use glam::Vec3;

/// Number of joints with a position (22 body + 2 palms).
pub const JOINT_COUNT: usize = 24;
/// Number of joints with a rotation (the palms have none).
pub const ROTATED_JOINT_COUNT: usize = 22;

/// Joint names, index order of the reference.
pub const JOINT_NAMES: [&str; JOINT_COUNT] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_palm",
    "right_palm",
];

/// Parent of each joint (`-1` for the root), the SMPL kintree with
/// parent(22) = 20 and parent(23) = 21.
pub const PARENTS: [i32; JOINT_COUNT] = [
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21,
];

/// A body: the rest offset of every joint from its parent (root: from the
/// origin), metres, internal z-up frame, body facing -y... see
/// `Skeleton::default_body` for the exact rest pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    /// Offset of each joint from its parent in the rest pose.
    pub rest_offsets: [Vec3; JOINT_COUNT],
}
