//! The reference "joints24" skeleton: 22 SMPL body joints plus the two palm
//! joints (SMPL-X left/right middle1), which are rigid leaves of the wrists,
//! and the forward kinematics every exporter and reader shares.
//!
//! # Rest pose and frame
//!
//! Offsets are in the internal frame: metres, right-handed, z up. The rest
//! pose is the SMPL T-pose rotated into z up by [`crate::rotation::SMPL_TO_INTERNAL`]
//! (`(x, y, z)_smpl ↦ (x, −z, y)`): **x points to the body's left, z up, and
//! the body faces −y**, arms straight out along ±x. A joint rotation of
//! identity means "as in this rest pose".
//!
//! OMOMO's and AMASS's global rotations act on SMPL's y-up rest offsets (an
//! upright body has a root rotation of +90° about x); convert them with
//! [`crate::rotation::global_rotation_from_smpl`] before building a
//! [`crate::HumanMotion`], and rest joint positions of an SMPL(-X) model with
//! `SMPL_TO_INTERNAL * p` before [`Skeleton::from_joint_positions`]. World
//! positions need no change: OMOMO's world is z up like ours.
//!
//! [`Skeleton::default_body`] is our own set of proportions for an average
//! adult of 1.70 m (floor to crown); it is not derived from any licensed body
//! model. Motions may carry any other [`Skeleton`], e.g. one measured with
//! [`Skeleton::from_joint_positions`].

use glam::{Quat, Vec3};

use crate::error::MotionError;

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

/// Stature (floor to crown) of [`Skeleton::default_body`], metres.
pub const DEFAULT_STATURE_M: f32 = 1.70;

/// Distance from the head joint up to the crown in the default body, metres;
/// the skeleton has no crown joint, so stature is head joint height plus this.
pub const DEFAULT_HEAD_TO_CROWN_M: f32 = 0.145;

/// Rest offsets of the default body (see the module doc for the frame).
/// The foot joints (ball of the foot) sit 2 cm above the floor.
const DEFAULT_OFFSETS: [[f32; 3]; JOINT_COUNT] = [
    [0.0, 0.0, 0.95],     // pelvis, from the floor origin
    [0.085, 0.0, -0.09],  // left_hip
    [-0.085, 0.0, -0.09], // right_hip
    [0.0, 0.0, 0.11],     // spine1
    [0.01, 0.0, -0.40],   // left_knee
    [-0.01, 0.0, -0.40],  // right_knee
    [0.0, 0.0, 0.135],    // spine2
    [0.0, 0.015, -0.39],  // left_ankle
    [0.0, 0.015, -0.39],  // right_ankle
    [0.0, 0.0, 0.055],    // spine3
    [0.0, -0.12, -0.05],  // left_foot
    [0.0, -0.12, -0.05],  // right_foot
    [0.0, 0.0, 0.215],    // neck
    [0.075, 0.0, 0.115],  // left_collar
    [-0.075, 0.0, 0.115], // right_collar
    [0.0, -0.01, 0.09],   // head
    [0.10, 0.0, 0.03],    // left_shoulder
    [-0.10, 0.0, 0.03],   // right_shoulder
    [0.26, 0.0, 0.0],     // left_elbow
    [-0.26, 0.0, 0.0],    // right_elbow
    [0.25, 0.0, 0.0],     // left_wrist
    [-0.25, 0.0, 0.0],    // right_wrist
    [0.09, 0.0, -0.005],  // left_palm
    [-0.09, 0.0, -0.005], // right_palm
];

/// The parent of `joint`, `None` for the root (and for indices past the end).
pub fn parent(joint: usize) -> Option<usize> {
    PARENTS.get(joint).and_then(|&p| usize::try_from(p).ok())
}

/// A body: the rest offset of every joint from its parent (root: from the
/// origin), metres, internal z-up frame, body facing −y (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    /// Offset of each joint from its parent in the rest pose.
    pub rest_offsets: [Vec3; JOINT_COUNT],
}

impl Default for Skeleton {
    fn default() -> Self {
        Self::default_body()
    }
}

impl Skeleton {
    /// Our default adult body, 1.70 m tall, standing on z = 0 in the rest
    /// T-pose.
    pub fn default_body() -> Self {
        Self {
            rest_offsets: DEFAULT_OFFSETS.map(Vec3::from_array),
        }
    }

    /// The default body scaled uniformly to a stature of `height_m` metres.
    pub fn scaled(height_m: f32) -> Result<Self, MotionError> {
        if !(height_m.is_finite() && height_m > 0.0) {
            return Err(MotionError::InvalidHeight { height_m });
        }
        let factor = height_m / DEFAULT_STATURE_M;
        let base = Self::default_body();
        Ok(Self {
            rest_offsets: base.rest_offsets.map(|o| o * factor),
        })
    }

    /// The skeleton whose rest pose has these joint positions (internal frame,
    /// the body in the rest orientation described in the module doc).
    pub fn from_joint_positions(positions: &[Vec3; JOINT_COUNT]) -> Self {
        let mut rest_offsets = [Vec3::ZERO; JOINT_COUNT];
        for (j, offset) in rest_offsets.iter_mut().enumerate() {
            *offset = match parent(j) {
                Some(p) => positions[j] - positions[p],
                None => positions[j],
            };
        }
        Self { rest_offsets }
    }

    /// Joint positions in the rest pose, with the root at its rest offset.
    pub fn rest_positions(&self) -> [Vec3; JOINT_COUNT] {
        let mut positions = [Vec3::ZERO; JOINT_COUNT];
        for j in 0..JOINT_COUNT {
            positions[j] = match parent(j) {
                Some(p) => positions[p] + self.rest_offsets[j],
                None => self.rest_offsets[j],
            };
        }
        positions
    }

    /// Length of the bone from each joint's parent to the joint, metres
    /// (0 for the root).
    pub fn bone_lengths(&self) -> [f32; JOINT_COUNT] {
        let mut lengths = [0.0; JOINT_COUNT];
        for (j, length) in lengths.iter_mut().enumerate().skip(1) {
            *length = self.rest_offsets[j].length();
        }
        lengths
    }

    /// How much bigger this body is than [`Self::default_body`]: the ratio of
    /// the summed bone lengths (1 for the default body, `h / 1.70` for
    /// [`Self::scaled`]`(h)`).
    pub fn size_factor(&self) -> f32 {
        let sum = |s: &Skeleton| s.bone_lengths().iter().sum::<f32>();
        sum(self) / sum(&Self::default_body())
    }

    /// Estimated stature (floor to crown), metres: [`DEFAULT_STATURE_M`]
    /// times [`Self::size_factor`].
    pub fn stature_m(&self) -> f32 {
        DEFAULT_STATURE_M * self.size_factor()
    }

    /// Forward kinematics: the world position of every joint and the global
    /// rotation of every rotated joint, from the root (pelvis) world position
    /// and the local rotations (the root's local rotation is its global one).
    ///
    /// The palms (22, 23) have no rotation: they are the wrists' rest offsets
    /// carried by the wrists' global rotations, as in the reference
    /// `quat_fk_torch`. The root's rest offset is not used: `root` replaces it.
    pub fn fk(
        &self,
        root: Vec3,
        local: &[Quat; ROTATED_JOINT_COUNT],
    ) -> ([Vec3; JOINT_COUNT], [Quat; ROTATED_JOINT_COUNT]) {
        let mut positions = [Vec3::ZERO; JOINT_COUNT];
        let mut global = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
        positions[0] = root;
        global[0] = local[0];
        for j in 1..JOINT_COUNT {
            // PARENTS lists every parent before its children, and only the
            // root has none, so `p < j` and is already computed.
            let p = PARENTS[j] as usize;
            positions[j] = positions[p] + global[p] * self.rest_offsets[j];
            if j < ROTATED_JOINT_COUNT {
                global[j] = global[p] * local[j];
            }
        }
        (positions, global)
    }

    /// The world positions of every joint for given global rotations and root
    /// position (FK without the local-to-global step).
    pub fn positions_from_global(
        &self,
        root: Vec3,
        global: &[Quat; ROTATED_JOINT_COUNT],
    ) -> [Vec3; JOINT_COUNT] {
        let mut positions = [Vec3::ZERO; JOINT_COUNT];
        positions[0] = root;
        for j in 1..JOINT_COUNT {
            let p = PARENTS[j] as usize;
            positions[j] = positions[p] + global[p] * self.rest_offsets[j];
        }
        positions
    }
}

/// Global rotations from local ones: `g_j = g_parent(j) · l_j`, `g_0 = l_0`.
pub fn local_to_global(local: &[Quat; ROTATED_JOINT_COUNT]) -> [Quat; ROTATED_JOINT_COUNT] {
    let mut global = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
    global[0] = local[0];
    for j in 1..ROTATED_JOINT_COUNT {
        global[j] = global[PARENTS[j] as usize] * local[j];
    }
    global
}

/// Local rotations from global ones: `l_j = g_parent(j)⁻¹ · g_j`, `l_0 = g_0`
/// (the reference `quat_ik_torch`). Inputs are expected to be unit
/// quaternions; results are renormalized.
pub fn global_to_local(global: &[Quat; ROTATED_JOINT_COUNT]) -> [Quat; ROTATED_JOINT_COUNT] {
    let mut local = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
    local[0] = global[0].normalize();
    for j in 1..ROTATED_JOINT_COUNT {
        local[j] = (global[PARENTS[j] as usize].inverse() * global[j]).normalize();
    }
    local
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_body_is_170_cm_and_stands_on_the_floor() {
        let rest = Skeleton::default_body().rest_positions();
        let crown = rest[15].z + DEFAULT_HEAD_TO_CROWN_M;
        assert!((crown - DEFAULT_STATURE_M).abs() < 1e-5, "crown at {crown}");
        assert!((rest[10].z - 0.02).abs() < 1e-5 && (rest[11].z - 0.02).abs() < 1e-5);
        // Left is +x, the toes point forward (-y).
        assert!(rest[1].x > 0.0 && rest[16].x > 0.0 && rest[22].x > 0.6);
        assert!(rest[10].y < rest[7].y);
        // Arm span (palm to palm) is close to stature, as for real adults.
        let span = rest[22].x - rest[23].x;
        assert!((1.45..1.65).contains(&span), "span {span}");
    }

    #[test]
    fn scaled_scales_stature_and_rejects_nonsense() {
        let tall = Skeleton::scaled(1.87).unwrap();
        let crown = tall.rest_positions()[15].z + DEFAULT_HEAD_TO_CROWN_M * 1.87 / 1.70;
        assert!((crown - 1.87).abs() < 1e-4);
        assert!(Skeleton::scaled(0.0).is_err());
        assert!(Skeleton::scaled(f32::NAN).is_err());
    }

    #[test]
    fn from_joint_positions_inverts_rest_positions() {
        let body = Skeleton::scaled(1.6).unwrap();
        let again = Skeleton::from_joint_positions(&body.rest_positions());
        for (a, b) in body.rest_offsets.iter().zip(again.rest_offsets.iter()) {
            assert!((*a - *b).length() < 1e-6);
        }
        assert!((body.bone_lengths()[18] - 0.26 * 1.6 / 1.7).abs() < 1e-6);
    }

    #[test]
    fn fk_of_identity_is_rest_pose_and_rotations_move_children() {
        let body = Skeleton::default_body();
        let rest = body.rest_positions();
        let (pos, glob) = body.fk(rest[0], &[Quat::IDENTITY; ROTATED_JOINT_COUNT]);
        for j in 0..JOINT_COUNT {
            assert!((pos[j] - rest[j]).length() < 1e-6);
        }
        assert!(glob.iter().all(|q| q.abs_diff_eq(Quat::IDENTITY, 1e-7)));
        // Turning the left elbow +90° about z (up) swings the forearm from +x
        // (the T-pose) to +y (behind the body).
        let mut local = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
        local[18] = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        let (pos, _) = body.fk(rest[0], &local);
        let forearm = pos[20] - pos[18];
        assert!(
            (forearm - Vec3::new(0.0, 0.25, 0.0)).length() < 1e-6,
            "{forearm}"
        );
        // The palm is a rigid leaf of the wrist.
        assert!((pos[22] - pos[20] - Vec3::new(0.0, 0.09, -0.005)).length() < 1e-6);
    }

    #[test]
    fn global_local_roundtrip() {
        let mut local = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
        for (j, q) in local.iter_mut().enumerate() {
            *q = Quat::from_euler(glam::EulerRot::XYZ, 0.1 * j as f32, -0.05 * j as f32, 0.3);
        }
        let back = global_to_local(&local_to_global(&local));
        for (a, b) in local.iter().zip(back.iter()) {
            assert!(a.dot(*b).abs() > 1.0 - 1e-6);
        }
    }
}
