//! Rotation representations used at the edges of the crate: OMOMO's 6D
//! rotations, axis-angle (SMPL/AMASS), and the change of frame between the
//! SMPL rest pose (y up) and our internal rest pose (z up).
//!
//! The 6D layout is the reference one: pytorch3d `matrix_to_rotation_6d`
//! keeps the first two **rows** of the rotation matrix,
//! `[r00, r01, r02, r10, r11, r12]`, and `rotation_6d_to_matrix` rebuilds it by
//! Gram–Schmidt with the rebuilt vectors as rows (OMOMO stores its global
//! joint rotations this way, see `shared/spec/omomo.md` §1).

use glam::{Mat3, Quat, Vec3};

use crate::skeleton::ROTATED_JOINT_COUNT;

/// The rotation that takes the SMPL rest frame (x = body's left, y up,
/// z = forward) to the internal rest frame (x = body's left, z up,
/// forward = −y): +90° about x, `(x, y, z) ↦ (x, −z, y)`.
///
/// Internal rest offsets are `SMPL_TO_INTERNAL * smpl_offset`, so a global
/// joint rotation `g_smpl` acting on SMPL rest offsets corresponds to the
/// internal global rotation `g_smpl * SMPL_TO_INTERNAL⁻¹`.
pub const SMPL_TO_INTERNAL: Quat = Quat::from_xyzw(
    std::f32::consts::FRAC_1_SQRT_2,
    0.0,
    0.0,
    std::f32::consts::FRAC_1_SQRT_2,
);

/// Our global joint rotation from a global rotation of the SMPL convention
/// (one acting on SMPL's y-up rest offsets, as OMOMO's and AMASS's global
/// rotations do): `g_smpl · S⁻¹` with `S =` [`SMPL_TO_INTERNAL`].
pub fn global_rotation_from_smpl(g_smpl: Quat) -> Quat {
    g_smpl * SMPL_TO_INTERNAL.inverse()
}

/// The SMPL-convention global rotation of one of ours: `g · S`, the inverse
/// of [`global_rotation_from_smpl`].
pub fn global_rotation_to_smpl(g: Quat) -> Quat {
    g * SMPL_TO_INTERNAL
}

/// The rotation from the internal z-up frame to the y-up frame of glTF and of
/// our BVH files: −90° about x, `(x, y, z) ↦ (x, z, −y)`.
pub const INTERNAL_TO_Y_UP: Quat = Quat::from_xyzw(
    -std::f32::consts::FRAC_1_SQRT_2,
    0.0,
    0.0,
    std::f32::consts::FRAC_1_SQRT_2,
);

/// Converts a point or offset from the internal z-up frame to y up.
pub fn z_up_to_y_up(v: Vec3) -> Vec3 {
    Vec3::new(v.x, v.z, -v.y)
}

/// Converts a point or offset from y up back to the internal z-up frame.
pub fn y_up_to_z_up(v: Vec3) -> Vec3 {
    Vec3::new(v.x, -v.z, v.y)
}

/// Converts a rotation expressed in the internal frame to the same physical
/// rotation expressed in the y-up frame (`C q C⁻¹`).
pub fn rotation_z_up_to_y_up(q: Quat) -> Quat {
    // Conjugation by the frame change is a permutation of the vector part.
    Quat::from_xyzw(q.x, q.z, -q.y, q.w)
}

/// Inverse of [`rotation_z_up_to_y_up`].
pub fn rotation_y_up_to_z_up(q: Quat) -> Quat {
    Quat::from_xyzw(q.x, -q.z, q.y, q.w)
}

/// The 6D representation of a rotation matrix: its first two rows,
/// pytorch3d `matrix_to_rotation_6d`.
pub fn matrix_to_rotation_6d(m: Mat3) -> [f32; 6] {
    let r0 = m.row(0);
    let r1 = m.row(1);
    [r0.x, r0.y, r0.z, r1.x, r1.y, r1.z]
}

/// The rotation matrix of a 6D representation by Gram–Schmidt, pytorch3d
/// `rotation_6d_to_matrix`: `b1 = a1/|a1|`, `b2 = normalize(a2 − (b1·a2) b1)`,
/// `b3 = b1 × b2`, rows `b1, b2, b3`.
///
/// Returns `None` when the two 3-vectors are zero, parallel or not finite, for
/// which no rotation is defined (pytorch3d returns a degenerate matrix there).
pub fn rotation_6d_to_matrix(d6: [f32; 6]) -> Option<Mat3> {
    let a1 = Vec3::new(d6[0], d6[1], d6[2]);
    let a2 = Vec3::new(d6[3], d6[4], d6[5]);
    let b1 = a1.try_normalize()?;
    let b2 = (a2 - b1.dot(a2) * b1).try_normalize()?;
    let b3 = b1.cross(b2);
    // glam matrices are built from columns; the rows are b1, b2, b3.
    Some(Mat3::from_cols(b1, b2, b3).transpose())
}

/// The 6D representation of a unit quaternion.
pub fn quat_to_rotation_6d(q: Quat) -> [f32; 6] {
    matrix_to_rotation_6d(Mat3::from_quat(q))
}

/// The unit quaternion of a 6D representation; `None` as in
/// [`rotation_6d_to_matrix`].
pub fn quat_from_rotation_6d(d6: [f32; 6]) -> Option<Quat> {
    rotation_6d_to_matrix(d6).map(|m| Quat::from_mat3(&m).normalize())
}

/// The 22 rotations of one frame as OMOMO's 132-number 6D block
/// (joint-major, `[72:204]` of the stage-2 vector).
pub fn frame_to_rotation_6d(
    rotations: &[Quat; ROTATED_JOINT_COUNT],
) -> [f32; 6 * ROTATED_JOINT_COUNT] {
    let mut out = [0.0; 6 * ROTATED_JOINT_COUNT];
    for (chunk, q) in out.chunks_exact_mut(6).zip(rotations) {
        chunk.copy_from_slice(&quat_to_rotation_6d(*q));
    }
    out
}

/// The 22 rotations of a 132-number 6D block; `None` if any joint's 6D
/// vector is degenerate (see [`rotation_6d_to_matrix`]).
pub fn frame_from_rotation_6d(
    d6: &[f32; 6 * ROTATED_JOINT_COUNT],
) -> Option<[Quat; ROTATED_JOINT_COUNT]> {
    let mut out = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
    for (q, chunk) in out.iter_mut().zip(d6.chunks_exact(6)) {
        // chunks_exact(6) yields slices of exactly 6 numbers.
        let v: [f32; 6] = [chunk[0], chunk[1], chunk[2], chunk[3], chunk[4], chunk[5]];
        *q = quat_from_rotation_6d(v)?;
    }
    Some(out)
}

/// The axis-angle vector (unit axis × angle in radians, angle in [0, π]) of a
/// rotation, as SMPL/AMASS `poses` store it.
pub fn quat_to_axis_angle(q: Quat) -> Vec3 {
    // q and −q are the same rotation; pick w ≥ 0 so the angle is at most π.
    let q = if q.w < 0.0 { -q } else { q };
    let v = Vec3::new(q.x, q.y, q.z);
    let sin_half = v.length();
    if sin_half < 1e-7 {
        // sin(θ/2) ≈ θ/2 near the identity, so the vector is 2·v.
        return 2.0 * v;
    }
    let angle = 2.0 * sin_half.atan2(q.w);
    v * (angle / sin_half)
}

/// The rotation of an axis-angle vector (axis × angle in radians).
pub fn quat_from_axis_angle(v: Vec3) -> Quat {
    let angle = v.length();
    if angle < 1e-8 {
        return Quat::from_xyzw(0.5 * v.x, 0.5 * v.y, 0.5 * v.z, 1.0).normalize();
    }
    Quat::from_axis_angle(v / angle, angle)
}

/// Flips quaternion signs in place so consecutive samples lie in the same
/// hemisphere (`dot ≥ 0`), which interpolators that do not take the short path
/// need. The rotations are unchanged.
pub fn make_hemisphere_continuous(samples: &mut [Quat]) {
    for i in 1..samples.len() {
        if samples[i].dot(samples[i - 1]) < 0.0 {
            samples[i] = -samples[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Quat, b: Quat) -> bool {
        a.dot(b).abs() > 1.0 - 1e-6
    }

    #[test]
    fn six_d_roundtrip_keeps_rotation() {
        let q = Quat::from_euler(glam::EulerRot::ZXY, 0.3, -1.1, 2.5);
        let d6 = quat_to_rotation_6d(q);
        assert!(close(quat_from_rotation_6d(d6).unwrap(), q));
    }

    #[test]
    fn six_d_is_first_two_rows() {
        // A rotation of 90° about z maps x to y: first row (0, -1, 0), second (1, 0, 0).
        let d6 = quat_to_rotation_6d(Quat::from_rotation_z(std::f32::consts::FRAC_PI_2));
        let expected = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0];
        for (a, b) in d6.iter().zip(expected) {
            assert!((a - b).abs() < 1e-6, "{d6:?}");
        }
    }

    #[test]
    fn frame_6d_and_smpl_conventions_roundtrip() {
        let frame: [Quat; ROTATED_JOINT_COUNT] = std::array::from_fn(|j| {
            Quat::from_euler(glam::EulerRot::XYZ, 0.1 * j as f32, -0.2, 0.05 * j as f32)
        });
        let back = frame_from_rotation_6d(&frame_to_rotation_6d(&frame)).unwrap();
        assert!(frame.iter().zip(&back).all(|(a, b)| close(*a, *b)));
        assert!(frame_from_rotation_6d(&[0.0; 132]).is_none());
        // An upright SMPL body (AMASS root_orient ≈ +90° about x) is our identity.
        assert!(close(
            global_rotation_from_smpl(SMPL_TO_INTERNAL),
            Quat::IDENTITY
        ));
        assert!(close(
            global_rotation_to_smpl(global_rotation_from_smpl(frame[5])),
            frame[5]
        ));
    }

    #[test]
    fn six_d_degenerate_is_none() {
        assert!(rotation_6d_to_matrix([0.0; 6]).is_none());
        assert!(rotation_6d_to_matrix([1.0, 0.0, 0.0, 2.0, 0.0, 0.0]).is_none());
        assert!(rotation_6d_to_matrix([f32::NAN, 0.0, 0.0, 0.0, 1.0, 0.0]).is_none());
    }

    #[test]
    fn axis_angle_roundtrip_including_near_pi_and_identity() {
        for v in [
            Vec3::new(0.2, -0.4, 0.1),
            Vec3::new(0.0, 0.0, 3.1),
            Vec3::new(1e-9, 0.0, 0.0),
            Vec3::ZERO,
        ] {
            let q = quat_from_axis_angle(v);
            let back = quat_to_axis_angle(q);
            assert!((back - v).length() < 1e-5, "{v} -> {back}");
        }
    }

    #[test]
    fn frame_changes_are_the_documented_rotations() {
        let v = Vec3::new(0.1, 0.2, 0.3);
        assert!((INTERNAL_TO_Y_UP * v - z_up_to_y_up(v)).length() < 1e-6);
        assert!((y_up_to_z_up(z_up_to_y_up(v)) - v).length() < 1e-7);
        // SMPL up (+y) becomes internal up (+z); SMPL forward (+z) becomes -y.
        assert!((SMPL_TO_INTERNAL * Vec3::Y - Vec3::Z).length() < 1e-6);
        assert!((SMPL_TO_INTERNAL * Vec3::Z + Vec3::Y).length() < 1e-6);
        let q = Quat::from_euler(glam::EulerRot::XYZ, 0.4, 0.2, -0.7);
        let expected = INTERNAL_TO_Y_UP * q * INTERNAL_TO_Y_UP.inverse();
        assert!(close(rotation_z_up_to_y_up(q), expected));
        assert!(close(rotation_y_up_to_z_up(rotation_z_up_to_y_up(q)), q));
    }
}
