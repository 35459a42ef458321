//! Rotation checks and repairs: orthonormality, reflections,
//! re-orthonormalisation by polar decomposition, quaternion normalisation
//! and hemisphere continuity.

use glam::{DMat3, DQuat};

/// Largest ‖RᵀR − I‖_F that is repaired rather than rejected.
pub const MAX_ORTHONORMAL_ERROR: f64 = 1e-2;

/// Below this ‖RᵀR − I‖_F a matrix is converted without repair (float32
/// round-off).
const REPAIR_THRESHOLD: f64 = 1e-5;

/// What is wrong with a rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RotationDefect {
    /// A value is NaN or infinite, or the quaternion is zero.
    NotFinite,
    /// ‖RᵀR − I‖_F (or |‖q‖² − 1| for a quaternion) is too large.
    NotOrthonormal {
        /// The measured error.
        error: f64,
    },
    /// det(R) ≤ 0: a reflection, not a rotation.
    Reflection {
        /// The determinant.
        det: f64,
    },
}

/// Checks that `m` is close to a rotation; returns ‖RᵀR − I‖_F.
fn orthonormal_error(m: DMat3) -> Result<f64, RotationDefect> {
    if !m.is_finite() {
        return Err(RotationDefect::NotFinite);
    }
    let det = m.determinant();
    if det.is_nan() || det <= 0.0 {
        return Err(RotationDefect::Reflection { det });
    }
    let gram = m.transpose() * m - DMat3::IDENTITY;
    let error = (gram.x_axis.length_squared()
        + gram.y_axis.length_squared()
        + gram.z_axis.length_squared())
    .sqrt();
    // Huge entries overflow to inf − inf = NaN: refuse those too.
    if error.is_nan() || error >= MAX_ORTHONORMAL_ERROR {
        return Err(RotationDefect::NotOrthonormal { error });
    }
    Ok(error)
}

/// `U Vᵀ` of the SVD `m = U Σ Vᵀ`: the rotation nearest to `m` in the
/// Frobenius norm (the orthogonal factor of the polar decomposition).
fn polar_rotation(m: DMat3, error: f64) -> Result<DMat3, RotationDefect> {
    let na = nalgebra::Matrix3::from_column_slice(&m.to_cols_array());
    let svd = na.svd(true, true);
    match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => {
            let r = u * v_t;
            let mut cols = [0.0; 9];
            cols.copy_from_slice(r.as_slice());
            Ok(DMat3::from_cols_array(&cols))
        }
        // Both factors were requested, so this arm is unreachable; treat it
        // as a defect rather than panicking.
        _ => Err(RotationDefect::NotOrthonormal { error }),
    }
}

/// The nearest rotation to `m`, by polar decomposition (via nalgebra's SVD),
/// when ‖RᵀR − I‖_F < [`MAX_ORTHONORMAL_ERROR`] and det > 0.
pub fn orthonormalize(m: DMat3) -> Result<DMat3, RotationDefect> {
    let error = orthonormal_error(m)?;
    polar_rotation(m, error)
}

/// A unit quaternion from a rotation matrix, with the checks of
/// [`orthonormalize`]. At round-off level (‖RᵀR − I‖_F < 1e-5: float32, or
/// six-decimal text) the matrix is converted directly (within ~1e-5 rad of the polar result),
/// which skips the SVD.
pub fn quat_from_matrix(m: DMat3) -> Result<DQuat, RotationDefect> {
    let error = orthonormal_error(m)?;
    let rotation = if error < REPAIR_THRESHOLD {
        m
    } else {
        polar_rotation(m, error)?
    };
    Ok(DQuat::from_mat3(&rotation).normalize())
}

/// A unit quaternion from a possibly slightly unnormalised one.
pub fn normalize_quat(q: DQuat) -> Result<DQuat, RotationDefect> {
    if !q.is_finite() || q.length_squared() < 1e-12 {
        return Err(RotationDefect::NotFinite);
    }
    let error = (q.length_squared() - 1.0).abs();
    if error.is_nan() || error >= 2.0 * MAX_ORTHONORMAL_ERROR {
        return Err(RotationDefect::NotOrthonormal { error });
    }
    Ok(q.normalize())
}

/// Negates quaternions so that each lies in the hemisphere of its
/// predecessor; returns how many were negated.
pub fn unify_hemispheres(quats: &mut [DQuat]) -> usize {
    let mut flips = 0;
    for i in 1..quats.len() {
        if quats[i].dot(quats[i - 1]) < 0.0 {
            quats[i] = -quats[i];
            flips += 1;
        }
    }
    flips
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn overflowing_matrices_and_quaternions_are_refused() {
        let huge = DMat3::from_diagonal(DVec3::splat(1e300));
        assert!(orthonormalize(huge).is_err());
        assert!(quat_from_matrix(huge).is_err());
        let skew =
            DMat3::from_cols_array(&[1e200, 1e200, 0.0, -1e200, 1e200, 0.0, 0.0, 0.0, 1e200]);
        assert!(quat_from_matrix(skew).is_err());
        assert!(normalize_quat(DQuat::from_xyzw(1e300, 1e300, 0.0, 0.0)).is_err());
        assert!(normalize_quat(DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0)).is_err());
    }
}
