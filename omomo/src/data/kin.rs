//! Kinematic helpers for the procedural animator: rotations that align
//! directions and frames, yaw handling, and analytic two-bone IK on **global**
//! joint rotations of a joints24 [`Skeleton`].
//!
//! All poses here are (root position, 22 global rotations); positions come
//! from [`Skeleton::positions_from_global`], the same FK every consumer uses.

use glam::{Mat3, Quat, Vec3};
use motion_format::{ROTATED_JOINT_COUNT, Skeleton};

/// A body pose: pelvis world position and global joint rotations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Pelvis (joint 0) world position, metres.
    pub root: Vec3,
    /// Global rotation of every rotated joint (rest pose = identity).
    pub global: [Quat; ROTATED_JOINT_COUNT],
}

/// The rotation taking the rest-pose heading (facing −y) to facing `yaw`,
/// where `yaw` is the angle of the facing direction in the xy plane.
pub fn heading(yaw: f32) -> Quat {
    Quat::from_rotation_z(yaw + std::f32::consts::FRAC_PI_2)
}

/// Facing yaw of a body whose pelvis has global rotation `pelvis`: the angle
/// of its forward direction (the rest −y axis) projected on the floor.
pub fn facing_yaw(pelvis: Quat) -> f32 {
    let f = pelvis * -Vec3::Y;
    f.y.atan2(f.x)
}

/// The smallest rotation taking direction `from` to direction `to` (neither
/// needs to be unit length; zero vectors give identity).
pub fn swing(from: Vec3, to: Vec3) -> Quat {
    match (from.try_normalize(), to.try_normalize()) {
        (Some(a), Some(b)) => Quat::from_rotation_arc(a, b),
        _ => Quat::IDENTITY,
    }
}

/// An orthonormal frame whose z axis is `up` and whose x axis is `side`
/// made orthogonal to it, as a rotation matrix (columns x, y, z). `None`
/// when the two are (nearly) parallel.
pub fn frame(up: Vec3, side: Vec3) -> Option<Mat3> {
    let z = up.try_normalize()?;
    let x = (side - side.dot(z) * z).try_normalize()?;
    Some(Mat3::from_cols(x, z.cross(x), z))
}

/// The rotation mapping the rest frame `(rest_up, rest_side)` onto the world
/// frame `(up, side)`.
pub fn align_frames(rest_up: Vec3, rest_side: Vec3, up: Vec3, side: Vec3) -> Option<Quat> {
    let rest = frame(rest_up, rest_side)?;
    let world = frame(up, side)?;
    Some(Quat::from_mat3(&(world * rest.transpose())).normalize())
}

/// Wraps an angle to `(-π, π]`.
pub fn wrap_angle(a: f32) -> f32 {
    let t = std::f32::consts::TAU;
    let w = (a + std::f32::consts::PI).rem_euclid(t) - std::f32::consts::PI;
    if w <= -std::f32::consts::PI { w + t } else { w }
}

/// Moves the chain `upper → mid → end` (joint indices of a leg or an arm) so
/// that the joint `end` reaches `target`, with the middle joint bending
/// towards `pole`. Only the global rotations of `upper` and `mid` change;
/// the end joint's own global rotation is left as it was. Out-of-reach
/// targets are approached along the line to them (99.9 % extension).
///
/// Returns the distance left between the end joint and the target.
pub fn two_bone_ik(
    skeleton: &Skeleton,
    pose: &mut Pose,
    [upper, mid, end]: [usize; 3],
    target: Vec3,
    pole: Vec3,
) -> f32 {
    let pos = skeleton.positions_from_global(pose.root, &pose.global);
    let a = pos[upper];
    let l1 = skeleton.rest_offsets[mid].length();
    let l2 = skeleton.rest_offsets[end].length();
    let to_target = target - a;
    let reach = (l1 + l2) * 0.999;
    let d = to_target.length().clamp((l1 - l2).abs() + 1e-4, reach);
    let Some(u) = to_target.try_normalize() else {
        return (pos[end] - target).length();
    };
    // Bend plane: towards the pole, perpendicular to the reach direction.
    let pole_dir = pole - a;
    let v = (pole_dir - pole_dir.dot(u) * u)
        .try_normalize()
        .or_else(|| u.any_orthonormal_vector().try_normalize())
        .unwrap_or(Vec3::X);
    let cos_a = ((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)).clamp(-1.0, 1.0);
    let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
    let m = a + l1 * (cos_a * u + sin_a * v);
    let e = a + d * u;

    let mid_local = pose.global[upper].inverse() * pose.global[mid];
    let upper_dir = pose.global[upper] * skeleton.rest_offsets[mid];
    pose.global[upper] = (swing(upper_dir, m - a) * pose.global[upper]).normalize();
    let mid_rot = pose.global[upper] * mid_local;
    let lower_dir = mid_rot * skeleton.rest_offsets[end];
    pose.global[mid] = (swing(lower_dir, e - m) * mid_rot).normalize();
    let after = skeleton.positions_from_global(pose.root, &pose.global);
    (after[end] - target).length()
}

/// Rotates the global rotations of `joints` by `q` (left-multiplied), e.g. to
/// bend a whole subtree about a world axis.
pub fn rotate_joints(pose: &mut Pose, joints: &[usize], q: Quat) {
    for &j in joints {
        pose.global[j] = (q * pose.global[j]).normalize();
    }
}

/// Every rotated joint in the subtree rooted at `root` (inclusive).
pub fn subtree(root: usize) -> Vec<usize> {
    let mut out = vec![root];
    for j in (root + 1)..ROTATED_JOINT_COUNT {
        let p = motion_format::PARENTS[j];
        if p >= 0 && out.contains(&(p as usize)) {
            out.push(j);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rest_pose(skeleton: &Skeleton) -> Pose {
        Pose {
            root: skeleton.rest_positions()[0],
            global: [Quat::IDENTITY; ROTATED_JOINT_COUNT],
        }
    }

    #[test]
    fn heading_and_facing_yaw_agree() {
        for yaw in [-3.0_f32, -1.0, 0.0, 0.5, 2.9] {
            assert!((wrap_angle(facing_yaw(heading(yaw)) - yaw)).abs() < 1e-5);
        }
        // Rest pose faces −y.
        assert!((facing_yaw(Quat::IDENTITY) + std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    }

    #[test]
    fn align_frames_maps_rest_to_world() {
        let q = align_frames(Vec3::Z, Vec3::X, Vec3::Y, -Vec3::X).expect("valid frames");
        assert!((q * Vec3::Z - Vec3::Y).length() < 1e-5);
        assert!((q * Vec3::X + Vec3::X).length() < 1e-5);
    }

    #[test]
    fn arm_ik_reaches_a_point_in_front_and_keeps_bone_lengths() {
        let body = Skeleton::default_body();
        let mut pose = rest_pose(&body);
        let target = Vec3::new(0.25, -0.3, 1.1);
        let pole = Vec3::new(0.6, 0.2, 0.9);
        let left = two_bone_ik(&body, &mut pose, [16, 18, 20], target, pole);
        assert!(left < 1e-4, "residual {left}");
        let pos = body.positions_from_global(pose.root, &pose.global);
        assert!(((pos[18] - pos[16]).length() - 0.26).abs() < 1e-4);
        assert!(((pos[20] - pos[18]).length() - 0.25).abs() < 1e-4);
        // The elbow bends towards the pole side (outward, +x).
        assert!(pos[18].x > (pos[16].x + pos[20].x) / 2.0);
    }

    #[test]
    fn out_of_reach_targets_extend_the_arm_towards_them() {
        let body = Skeleton::default_body();
        let mut pose = rest_pose(&body);
        let left = two_bone_ik(
            &body,
            &mut pose,
            [16, 18, 20],
            Vec3::new(2.0, -1.0, 1.4),
            Vec3::Z,
        );
        let pos = body.positions_from_global(pose.root, &pose.global);
        assert!(left > 1.0);
        assert!(((pos[20] - pos[16]).length() - 0.51).abs() < 2e-3);
    }

    #[test]
    fn subtree_of_the_left_collar_is_the_left_arm() {
        assert_eq!(subtree(13), vec![13, 16, 18, 20]);
        assert_eq!(subtree(9).len(), 11);
    }
}
