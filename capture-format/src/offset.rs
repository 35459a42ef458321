//! The camera-to-object rig offset `T_obj_cam` (`T_O_C`): the phone camera's
//! pose in the object frame, constant for a rigid mount.
//!
//! This module owns the offset's file schema, its validation, the CV → GL
//! camera-axes conversion and the calibration helper that recovers the offset
//! from frames where both the camera and the object pose are known
//! (arkit spec §14).
//!
//! Frames and units: the object frame **is the mesh file's own frame**, as
//! written (metres after unit scaling, the file's origin and axes, whichever
//! is up); the camera frame uses GL axes (x right, y up, looking down -z) once
//! parsed. Object poses follow as `T_W_O(t) = T_W_C(t) · inv(T_O_C)`;
//! [`crate::build_capture`] then carries them into the internal z-up object
//! frame the mesh was re-expressed in.
//!
//! File schema (`omomo-rig-offset`, version 1), either a row-major 4×4
//! matrix or a translation plus quaternion:
//!
//! ```json
//! {"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl",
//!  "matrix": [1,0,0,0, 0,1,0,0.05, 0,0,1,0.12, 0,0,0,1]}
//! {"format": "omomo-rig-offset", "version": 1, "camera_axes": "cv",
//!  "translation": [0, 0.05, 0.12], "rotation": [0, 0, 0, 1], "rotation_order": "xyzw"}
//! ```
//!
//! Without a file, [`RigOffset::assumed_default`] places the camera at the
//! object origin with its GL axes equal to the object axes (identity), and
//! the capture report says so loudly.

use glam::{DMat3, DQuat, DVec3};
use nalgebra::{Matrix3, SVD};
use serde::Deserialize;

use crate::geometry::{RigidPose, gl_cv_flip};

/// The schema name in the `format` field.
pub const RIG_OFFSET_FORMAT: &str = "omomo-rig-offset";
/// The schema version this crate reads.
pub const RIG_OFFSET_VERSION: u32 = 1;

/// Largest tolerated deviation of `RᵀR` from identity (and of a quaternion
/// norm from 1): hand-typed 4-decimal values are off by ~1e-4.
const ORTHONORMAL_TOLERANCE: f64 = 1e-3;
/// Largest plausible camera-to-object-origin distance, metres.
const MAX_LEVER_ARM_M: f64 = 10.0;

/// Camera-axes convention of an offset as written in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraAxes {
    /// ARKit / OpenGL: x right, y up, looking down -z.
    Gl,
    /// OpenCV: x right, y down, looking down +z.
    Cv,
}

/// Where an offset came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OffsetSource {
    /// Read from a user-supplied `omomo-rig-offset` file.
    Given,
    /// Estimated by [`calibrate_offset`].
    Calibrated,
    /// Nothing was given: [`RigOffset::assumed_default`].
    Default,
}

/// A rig offset `T_O_C` with GL camera axes.
#[derive(Debug, Clone, PartialEq)]
pub struct RigOffset {
    /// The camera pose in the object frame, GL camera axes, metres.
    pub obj_from_cam: RigidPose,
    /// Where it came from.
    pub source: OffsetSource,
    /// The mesh the offset was measured against, when the file names it.
    pub mesh: Option<String>,
}

impl RigOffset {
    /// An offset given in code, converting from `axes` to GL.
    pub fn new(obj_from_cam: RigidPose, axes: CameraAxes, source: OffsetSource) -> Self {
        Self {
            obj_from_cam: to_gl(obj_from_cam, axes),
            source,
            mesh: None,
        }
    }

    /// The documented default when no offset is given: the camera sits at the
    /// object origin and its GL axes are the object axes (`T_O_C` = identity).
    /// Object poses are then the camera poses, which is only right if the
    /// mesh was exported in the phone's frame.
    pub fn assumed_default() -> Self {
        Self {
            obj_from_cam: RigidPose::IDENTITY,
            source: OffsetSource::Default,
            mesh: None,
        }
    }
}

/// `T_O_Cgl = T_O_Ccv · F` (F is its own inverse, so the same flip converts
/// either way).
fn to_gl(pose: RigidPose, axes: CameraAxes) -> RigidPose {
    match axes {
        CameraAxes::Gl => pose,
        CameraAxes::Cv => pose.mul(&RigidPose::new(gl_cv_flip(), DVec3::ZERO)),
    }
}

/// Why a rig offset could not be read or calibrated.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OffsetError {
    /// The file is not JSON of the `omomo-rig-offset` schema.
    #[error("rig offset: invalid json: {reason}")]
    Json {
        /// The serde error (names the field and position).
        reason: String,
    },
    /// The `format` field names another schema.
    #[error("rig offset: format is `{found}`, expected `omomo-rig-offset`")]
    WrongFormat {
        /// The value found.
        found: String,
    },
    /// The `version` is not one this crate reads.
    #[error("rig offset: version {found} is not supported (expected 1)")]
    UnsupportedVersion {
        /// The value found.
        found: u32,
    },
    /// Neither or both of `matrix` and `translation` + `rotation` were given,
    /// or a field that belongs to the other form appears.
    #[error("rig offset: {reason}")]
    Shape {
        /// What was expected.
        reason: String,
    },
    /// A value is NaN or infinite.
    #[error("rig offset: field `{field}` is not finite")]
    NonFinite {
        /// The field name.
        field: &'static str,
    },
    /// The matrix's last row is not `0 0 0 1`.
    #[error("rig offset: matrix last row is {row:?}, expected [0, 0, 0, 1] (is it column-major?)")]
    NotRigid {
        /// The last row as given.
        row: [f64; 4],
    },
    /// The rotation part is not orthonormal with determinant +1.
    #[error(
        "rig offset: rotation is not a proper rotation (|RᵀR - I| = {deviation:.2e}, det = {determinant:.4})"
    )]
    NotOrthonormal {
        /// Largest entry of `|RᵀR - I|`.
        deviation: f64,
        /// `det(R)`; -1 means a reflection.
        determinant: f64,
    },
    /// The quaternion is not of unit length.
    #[error("rig offset: rotation quaternion has norm {norm:.6}, expected 1")]
    NotUnitQuaternion {
        /// The norm found.
        norm: f64,
    },
    /// The camera is implausibly far from the object origin.
    #[error("rig offset: translation is {distance_m:.2} m, more than 10 m (is it in mm?)")]
    ImplausibleTranslation {
        /// `|t|`, metres.
        distance_m: f64,
    },
    /// Calibration got a different number of camera and object poses.
    #[error("calibration: {cameras} camera poses but {objects} object poses")]
    LengthMismatch {
        /// Camera poses given.
        cameras: usize,
        /// Object poses given.
        objects: usize,
    },
    /// Calibration got no frames.
    #[error("calibration: no frames")]
    NoFrames,
    /// A calibration pose is not finite.
    #[error("calibration: frame {frame} has a non-finite pose")]
    NonFinitePose {
        /// The frame index.
        frame: usize,
    },
    /// The per-frame rotations disagree so much that they have no mean.
    #[error(
        "calibration: per-frame rotations have no well-defined mean (smallest singular value {singular_value:.3})"
    )]
    DegenerateMean {
        /// Smallest singular value of the summed rotation matrices / N.
        singular_value: f64,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct OffsetFileV1 {
    format: String,
    version: u32,
    camera_axes: AxesField,
    #[serde(default)]
    mesh: Option<String>,
    #[serde(default)]
    matrix: Option<[f64; 16]>,
    #[serde(default)]
    translation: Option<[f64; 3]>,
    #[serde(default)]
    rotation: Option<[f64; 4]>,
    #[serde(default)]
    rotation_order: Option<OrderField>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum AxesField {
    Gl,
    Cv,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum OrderField {
    Xyzw,
    Wxyz,
}

/// Reads an `omomo-rig-offset` JSON file (see the module docs).
pub fn parse_rig_offset(bytes: &[u8]) -> Result<RigOffset, OffsetError> {
    let file: OffsetFileV1 = serde_json::from_slice(bytes).map_err(|e| OffsetError::Json {
        reason: e.to_string(),
    })?;
    if file.format != RIG_OFFSET_FORMAT {
        return Err(OffsetError::WrongFormat { found: file.format });
    }
    if file.version != RIG_OFFSET_VERSION {
        return Err(OffsetError::UnsupportedVersion {
            found: file.version,
        });
    }
    let pose = match (file.matrix, file.translation, file.rotation) {
        (Some(matrix), None, None) => {
            if file.rotation_order.is_some() {
                return Err(OffsetError::Shape {
                    reason: "rotation_order applies to `rotation`, not `matrix`".to_string(),
                });
            }
            pose_from_matrix(&matrix)?
        }
        (None, Some(translation), Some(rotation)) => {
            let order = file.rotation_order.unwrap_or(OrderField::Xyzw);
            pose_from_parts(translation, rotation, order)?
        }
        _ => {
            return Err(OffsetError::Shape {
                reason: "give either `matrix` or both `translation` and `rotation`".to_string(),
            });
        }
    };
    let axes = match file.camera_axes {
        AxesField::Gl => CameraAxes::Gl,
        AxesField::Cv => CameraAxes::Cv,
    };
    let mut offset = RigOffset::new(pose, axes, OffsetSource::Given);
    offset.mesh = file.mesh;
    Ok(offset)
}

fn check_lever_arm(t: DVec3) -> Result<(), OffsetError> {
    let distance_m = t.length();
    if distance_m > MAX_LEVER_ARM_M {
        return Err(OffsetError::ImplausibleTranslation { distance_m });
    }
    Ok(())
}

/// A pose from a row-major 4×4 matrix, checking it is rigid.
fn pose_from_matrix(m: &[f64; 16]) -> Result<RigidPose, OffsetError> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(OffsetError::NonFinite { field: "matrix" });
    }
    let row = [m[12], m[13], m[14], m[15]];
    let expected = [0.0, 0.0, 0.0, 1.0];
    if row.iter().zip(expected).any(|(a, b)| (a - b).abs() > 1e-6) {
        return Err(OffsetError::NotRigid { row });
    }
    // DMat3::from_cols takes columns; the file is row-major.
    let rotation = DMat3::from_cols(
        DVec3::new(m[0], m[4], m[8]),
        DVec3::new(m[1], m[5], m[9]),
        DVec3::new(m[2], m[6], m[10]),
    );
    let deviation = (rotation.transpose() * rotation - DMat3::IDENTITY)
        .to_cols_array()
        .iter()
        .fold(0.0f64, |acc, v| acc.max(v.abs()));
    let determinant = rotation.determinant();
    if deviation > ORTHONORMAL_TOLERANCE || determinant <= 0.0 {
        return Err(OffsetError::NotOrthonormal {
            deviation,
            determinant,
        });
    }
    let translation = DVec3::new(m[3], m[7], m[11]);
    check_lever_arm(translation)?;
    Ok(RigidPose::new(nearest_rotation(&rotation), translation))
}

fn pose_from_parts(
    translation: [f64; 3],
    rotation: [f64; 4],
    order: OrderField,
) -> Result<RigidPose, OffsetError> {
    if translation.iter().any(|v| !v.is_finite()) {
        return Err(OffsetError::NonFinite {
            field: "translation",
        });
    }
    if rotation.iter().any(|v| !v.is_finite()) {
        return Err(OffsetError::NonFinite { field: "rotation" });
    }
    let [a, b, c, d] = rotation;
    let q = match order {
        OrderField::Xyzw => DQuat::from_xyzw(a, b, c, d),
        OrderField::Wxyz => DQuat::from_xyzw(b, c, d, a),
    };
    let norm = q.length();
    if (norm - 1.0).abs() > ORTHONORMAL_TOLERANCE {
        return Err(OffsetError::NotUnitQuaternion { norm });
    }
    let translation = DVec3::from_array(translation);
    check_lever_arm(translation)?;
    Ok(RigidPose::new(q.normalize(), translation))
}

/// The rotation nearest to `m` in the Frobenius norm (polar decomposition via
/// SVD, `U · diag(1, 1, det(UVᵀ)) · Vᵀ`), as a unit quaternion.
fn nearest_rotation(m: &DMat3) -> DQuat {
    let c = m.to_cols_array();
    let na = Matrix3::from_column_slice(&c);
    let svd = SVD::new(na, true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        // SVD::new with both flags set always returns U and Vᵀ; fall back to
        // glam's direct conversion rather than panic.
        return DQuat::from_mat3(m).normalize();
    };
    let mut correction = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        correction[(2, 2)] = -1.0;
    }
    let r = u * correction * v_t;
    let cols: [f64; 9] = r.as_slice().try_into().unwrap_or(c);
    DQuat::from_mat3(&DMat3::from_cols_array(&cols)).normalize()
}

/// Spread of per-frame estimates around their mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// Root mean square distance to the mean.
    pub rms: f64,
    /// Largest distance to the mean.
    pub max: f64,
}

/// The result of [`calibrate_offset`].
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The mean offset (source [`OffsetSource::Calibrated`]).
    pub offset: RigOffset,
    /// Angles between the per-frame rotations and the mean, degrees.
    pub rotation_spread_deg: Spread,
    /// Distances between the per-frame translations and the mean, metres.
    pub translation_spread_m: Spread,
    /// Frames used.
    pub frames: usize,
}

/// Estimates `T_O_C` from frames where both the camera pose `T_W_C` (GL
/// axes) and the object pose `T_W_O` are known in the same world: per frame
/// `T_O_C = inv(T_W_O) · T_W_C`, then the chordal mean of the rotations (SVD
/// of ΣR, determinant fixed to +1) and the mean of the translations. The
/// spread is the calibration error; a large one means the mount moved or the
/// object poses are wrong.
pub fn calibrate_offset(
    camera_poses: &[RigidPose],
    object_poses: &[RigidPose],
) -> Result<Calibration, OffsetError> {
    if camera_poses.len() != object_poses.len() {
        return Err(OffsetError::LengthMismatch {
            cameras: camera_poses.len(),
            objects: object_poses.len(),
        });
    }
    if camera_poses.is_empty() {
        return Err(OffsetError::NoFrames);
    }
    let mut estimates = Vec::with_capacity(camera_poses.len());
    for (frame, (camera, object)) in camera_poses.iter().zip(object_poses).enumerate() {
        let finite = |p: &RigidPose| p.rotation.is_finite() && p.translation.is_finite();
        if !finite(camera) || !finite(object) || object.rotation.length() < 1e-9 {
            return Err(OffsetError::NonFinitePose { frame });
        }
        let object = RigidPose::new(object.rotation.normalize(), object.translation);
        estimates.push(object.inverse().mul(camera));
    }
    let n = estimates.len() as f64;
    let sum = estimates
        .iter()
        .fold(DMat3::ZERO, |acc, e| acc + e.rotation_matrix());
    let mean_matrix = sum * (1.0 / n);
    let c = mean_matrix.to_cols_array();
    let singular = SVD::new(Matrix3::from_column_slice(&c), false, false).singular_values;
    let smallest = singular.min();
    // Rotations spread over more than ~±90° about some axis make ΣR nearly
    // singular; the mean then means nothing.
    if smallest < 0.1 {
        return Err(OffsetError::DegenerateMean {
            singular_value: smallest,
        });
    }
    let rotation = nearest_rotation(&mean_matrix);
    let translation = estimates.iter().map(|e| e.translation).sum::<DVec3>() / n;
    let angles: Vec<f64> = estimates
        .iter()
        .map(|e| e.rotation.angle_between(rotation).to_degrees())
        .collect();
    let distances: Vec<f64> = estimates
        .iter()
        .map(|e| e.translation.distance(translation))
        .collect();
    Ok(Calibration {
        offset: RigOffset {
            obj_from_cam: RigidPose::new(rotation, translation),
            source: OffsetSource::Calibrated,
            mesh: None,
        },
        rotation_spread_deg: spread(&angles),
        translation_spread_m: spread(&distances),
        frames: estimates.len(),
    })
}

fn spread(values: &[f64]) -> Spread {
    let n = values.len().max(1) as f64;
    Spread {
        rms: (values.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
        max: values.iter().copied().fold(0.0, f64::max),
    }
}
