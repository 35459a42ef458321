//! Rigid transforms and the fixed axis conventions used at the crate's
//! boundaries.
//!
//! Everything here is f64: ARKit timestamps and poses are parsed in double
//! precision so that conversions can be checked to 1e-9; the f32 model side
//! converts once, at the boundary.

use glam::{DMat3, DMat4, DQuat, DVec3};

/// A rigid transform `T_A_B`: maps coordinates in frame B to frame A,
/// `p_A = rotation * p_B + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidPose {
    /// Unit quaternion (glam order x, y, z, w).
    pub rotation: DQuat,
    /// Translation in metres.
    pub translation: DVec3,
}

impl RigidPose {
    /// The identity transform.
    pub const IDENTITY: Self = Self {
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
    };

    /// Builds a pose from a rotation and a translation.
    pub fn new(rotation: DQuat, translation: DVec3) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// `self · other` (apply `other` first).
    pub fn mul(&self, other: &RigidPose) -> RigidPose {
        RigidPose {
            rotation: (self.rotation * other.rotation).normalize(),
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// The inverse transform `T_B_A`.
    pub fn inverse(&self) -> RigidPose {
        let inv = self.rotation.conjugate();
        RigidPose {
            rotation: inv,
            translation: -(inv * self.translation),
        }
    }

    /// Applies the transform to a point.
    pub fn transform_point(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    /// As a 4×4 homogeneous matrix.
    pub fn to_mat4(&self) -> DMat4 {
        DMat4::from_rotation_translation(self.rotation, self.translation)
    }

    /// The rotation as a 3×3 matrix.
    pub fn rotation_matrix(&self) -> DMat3 {
        DMat3::from_quat(self.rotation)
    }
}

/// Rotation that maps the ARKit world (y up) to the internal world (z up):
/// `(x, y, z)_zup = (x, -z, y)_yup`, a +90° rotation about x.
pub fn yup_to_zup() -> DQuat {
    DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2)
}

/// Right-multiplying a GL-axes camera pose by this gives the CV-axes pose
/// (and vice versa): a 180° rotation about the camera x axis,
/// `F = diag(1, -1, -1)`.
pub fn gl_cv_flip() -> DQuat {
    DQuat::from_xyzw(1.0, 0.0, 0.0, 0.0)
}
