//! AMASS-style SMPL-X `.npz` export ([`write_npz`]): an uncompressed zip of
//! `.npy` (format 1.0) arrays, as `numpy.load` and the SMPL-X Blender add-on
//! read them.
//!
//! # Keys
//!
//! | key | shape | dtype | content |
//! |---|---|---|---|
//! | `trans` | (T, 3) | `<f8` | SMPL-X translation: pelvis − [`SMPLX_NEUTRAL_PELVIS_REST`] |
//! | `root_orient` | (T, 3) | `<f8` | pelvis global rotation, axis-angle |
//! | `pose_body` | (T, 63) | `<f8` | joints 1–21, local axis-angle |
//! | `pose_hand` | (T, 90) | `<f8` | zero (flat hands) |
//! | `pose_jaw` | (T, 3) | `<f8` | zero |
//! | `pose_eye` | (T, 6) | `<f8` | zero |
//! | `poses` | (T, 165) | `<f8` | `root_orient, pose_body, pose_jaw, pose_eye, pose_hand` (55 SMPL-X joints) |
//! | `betas` | (16,) | `<f8` | zero (the mean SMPL-X shape; our skeleton's proportions are not a shape) |
//! | `num_betas` | () | `<i8` | 16 |
//! | `mocap_frame_rate` | () | `<f8` | fps |
//! | `mocap_time_length` | () | `<f8` | T / fps, seconds |
//! | `gender` | () | `<U7` | `neutral` |
//! | `surface_model_type` | () | `<U5` | `smplx` |
//!
//! # Mapping from joints24
//!
//! Joints 0–21 of joints24 *are* SMPL-X body joints 0–21 (same names, same
//! order, same kintree); the palms (22, 23, SMPL-X `left/right_middle1`) have
//! no rotation of their own and the finger joints stay zero.
//!
//! AMASS's world is **z up**, like ours, so world positions are unchanged. The
//! SMPL-X rest pose, however, is y up (x left, z forward), while our rest
//! pose is that pose turned by `S =` [`SMPL_TO_INTERNAL`] (+90° about x).
//! With `o_internal = S · o_smpl`, a global rotation `G` of ours acts like
//! `G · S` on SMPL-X offsets, so:
//! - `root_orient = axis_angle(G_0 · S)` (a body standing upright has
//!   `root_orient ≈ (π/2, 0, 0)`, as in AMASS),
//! - `pose_body[j] = axis_angle(S⁻¹ · L_j · S)` for the local rotation `L_j`.
//!
//! SMPL-X rotates the body about its rest pelvis `J_0` and then adds `trans`,
//! so `pelvis_world = J_0 + trans`. We do not ship the (licensed) body model,
//! so `J_0` is the published neutral-model, zero-betas value
//! [`SMPLX_NEUTRAL_PELVIS_REST`]; a viewer using another gender or shape moves
//! the pelvis by the difference of rest pelvis positions (a few mm to cm).

use std::io::{Cursor, Write};

use glam::{Quat, Vec3};
use zip::write::SimpleFileOptions;

use crate::error::MotionError;
use crate::motion::HumanMotion;
use crate::rotation::{SMPL_TO_INTERNAL, quat_to_axis_angle};
use crate::skeleton::ROTATED_JOINT_COUNT;

/// Rest position of the SMPL-X neutral pelvis with zero betas, metres, in the
/// model's own y-up frame (the `J_0` of the public model, as quoted by several
/// open-source SMPL-X tools).
pub const SMPLX_NEUTRAL_PELVIS_REST: Vec3 = Vec3::new(0.003_123_26, -0.351_407_47, 0.012_036_55);

/// Number of SMPL-X joints in `poses` (body 22 + jaw + 2 eyes + 2 × 15 fingers).
pub const SMPLX_POSE_JOINTS: usize = 55;
/// Number of shape coefficients written (AMASS SMPL-X uses 16).
pub const NUM_BETAS: usize = 16;

/// A `.npy` array ready to be stored.
struct Npy {
    descr: &'static str,
    shape: Vec<usize>,
    data: Vec<u8>,
}

impl Npy {
    fn f64s(shape: Vec<usize>, values: impl IntoIterator<Item = f64>) -> Self {
        let mut data = Vec::new();
        for v in values {
            data.extend_from_slice(&v.to_le_bytes());
        }
        Npy {
            descr: "<f8",
            shape,
            data,
        }
    }

    fn scalar_f64(value: f64) -> Self {
        Self::f64s(Vec::new(), [value])
    }

    fn scalar_i64(value: i64) -> Self {
        Npy {
            descr: "<i8",
            shape: Vec::new(),
            data: value.to_le_bytes().to_vec(),
        }
    }

    /// A 0-d unicode string array (`<U{n}`, UCS-4 little-endian). `text` is
    /// one of our ASCII constants, so its length is the character count.
    fn scalar_str(descr: &'static str, text: &str) -> Self {
        Npy {
            descr,
            shape: Vec::new(),
            data: text
                .chars()
                .flat_map(|c| u32::from(c).to_le_bytes())
                .collect(),
        }
    }

    /// The complete `.npy` bytes: magic, version 1.0, header length, the
    /// header dict padded with spaces to a multiple of 64 bytes and ended by a
    /// newline, then the data (C order).
    fn to_bytes(&self) -> Vec<u8> {
        let shape = match self.shape.as_slice() {
            [] => "()".to_owned(),
            [n] => format!("({n},)"),
            dims => format!(
                "({})",
                dims.iter()
                    .map(usize::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        let mut header = format!(
            "{{'descr': '{}', 'fortran_order': False, 'shape': {shape}, }}",
            self.descr
        );
        // 10 bytes of preamble (6 magic, 2 version, 2 length) + header + '\n'.
        let unpadded = 10 + header.len() + 1;
        header.extend(std::iter::repeat_n(
            ' ',
            unpadded.next_multiple_of(64) - unpadded,
        ));
        header.push('\n');
        let mut bytes = Vec::with_capacity(10 + header.len() + self.data.len());
        bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
        // The header is a few dozen bytes, far below u16::MAX.
        bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        bytes.extend_from_slice(&self.data);
        bytes
    }
}

/// The SMPL-X pose of one frame: `root_orient` (3) and `pose_body` (63).
fn smplx_pose(local: &[Quat; ROTATED_JOINT_COUNT]) -> (Vec3, [Vec3; ROTATED_JOINT_COUNT - 1]) {
    let s = SMPL_TO_INTERNAL;
    let root = quat_to_axis_angle(local[0] * s);
    let mut body = [Vec3::ZERO; ROTATED_JOINT_COUNT - 1];
    for (j, aa) in body.iter_mut().enumerate() {
        *aa = quat_to_axis_angle(s.inverse() * local[j + 1] * s);
    }
    (root, body)
}

fn vec3_f64(v: Vec3) -> [f64; 3] {
    [f64::from(v.x), f64::from(v.y), f64::from(v.z)]
}

/// Writes `motion` as an AMASS-style SMPL-X `.npz` (see the module doc for
/// the keys and the joint mapping).
pub fn write_npz(motion: &HumanMotion, out: &mut impl Write) -> Result<(), MotionError> {
    motion.validate()?;
    let t = motion.frame_count();
    let poses: Vec<(Vec3, [Vec3; ROTATED_JOINT_COUNT - 1])> =
        motion.local_rotations.iter().map(smplx_pose).collect();
    let zeros = |n: usize| Npy::f64s(vec![t, n], std::iter::repeat_n(0.0, t * n));
    let trans = motion
        .root_translation
        .iter()
        .flat_map(|p| vec3_f64(*p - SMPLX_NEUTRAL_PELVIS_REST));
    let root_orient = poses.iter().flat_map(|(root, _)| vec3_f64(*root));
    let pose_body = poses
        .iter()
        .flat_map(|(_, body)| body.iter().flat_map(|v| vec3_f64(*v)));
    // 55 joints: root, 21 body, then jaw, two eyes and 30 finger joints at zero.
    let rest_of_poses = (SMPLX_POSE_JOINTS - ROTATED_JOINT_COUNT) * 3;
    let all_poses = poses.iter().flat_map(|(root, body)| {
        vec3_f64(*root)
            .into_iter()
            .chain(body.iter().flat_map(|v| vec3_f64(*v)))
            .chain(std::iter::repeat_n(0.0, rest_of_poses))
    });
    let fps = f64::from(motion.fps);
    let arrays = [
        ("trans", Npy::f64s(vec![t, 3], trans)),
        ("root_orient", Npy::f64s(vec![t, 3], root_orient)),
        ("pose_body", Npy::f64s(vec![t, 63], pose_body)),
        ("pose_hand", zeros(90)),
        ("pose_jaw", zeros(3)),
        ("pose_eye", zeros(6)),
        (
            "poses",
            Npy::f64s(vec![t, SMPLX_POSE_JOINTS * 3], all_poses),
        ),
        ("betas", Npy::f64s(vec![NUM_BETAS], [0.0; NUM_BETAS])),
        ("num_betas", Npy::scalar_i64(NUM_BETAS as i64)),
        ("mocap_frame_rate", Npy::scalar_f64(fps)),
        ("mocap_time_length", Npy::scalar_f64(t as f64 / fps)),
        ("gender", Npy::scalar_str("<U7", "neutral")),
        ("surface_model_type", Npy::scalar_str("<U5", "smplx")),
    ];

    // The zip writer needs to seek back to patch sizes, so the archive is
    // built in memory and then copied out.
    let mut zip = zip::ZipWriter::new(Cursor::new(Vec::new()));
    for (key, array) in &arrays {
        let entry = format!("{key}.npy");
        let bytes = array.to_bytes();
        let options = SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored)
            .large_file(bytes.len() as u64 >= u64::from(u32::MAX));
        zip.start_file(entry.as_str(), options)
            .map_err(|source| MotionError::Zip {
                entry: entry.clone(),
                source,
            })?;
        zip.write_all(&bytes)
            .map_err(MotionError::io("writing npz entry"))?;
    }
    let archive = zip
        .finish()
        .map_err(|source| MotionError::Zip {
            entry: "central directory".to_owned(),
            source,
        })?
        .into_inner();
    out.write_all(&archive)
        .map_err(MotionError::io("writing npz"))?;
    out.flush().map_err(MotionError::io("writing npz"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_padded_to_64_and_ends_with_newline() {
        let bytes = Npy::f64s(vec![2, 3], [0.0; 6]).to_bytes();
        let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0);
        assert_eq!(bytes[10 + header_len - 1], b'\n');
        let header = std::str::from_utf8(&bytes[10..10 + header_len]).unwrap();
        assert!(header.starts_with("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }"));
        assert_eq!(bytes.len(), 10 + header_len + 48);
        let scalar = Npy::scalar_str("<U5", "smplx").to_bytes();
        assert!(
            std::str::from_utf8(&scalar[10..74])
                .unwrap()
                .contains("'shape': ()")
        );
        assert_eq!(
            &scalar[scalar.len() - 20..scalar.len() - 16],
            &[b's', 0, 0, 0]
        );
    }

    #[test]
    fn upright_rest_pose_has_amass_root_orient() {
        let (root, body) = smplx_pose(&[Quat::IDENTITY; ROTATED_JOINT_COUNT]);
        assert!((root - Vec3::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0)).length() < 1e-6);
        assert!(body.iter().all(|v| v.length() < 1e-6));
        // Flexing the left knee (about internal x) is a flexion about SMPL x too.
        let mut local = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
        local[4] = Quat::from_rotation_x(0.8);
        let (_, body) = smplx_pose(&local);
        assert!((body[3] - Vec3::new(0.8, 0.0, 0.0)).length() < 1e-6);
        // A turn about internal up (z) is a turn about SMPL up (y).
        local[4] = Quat::from_rotation_z(0.5);
        let (_, body) = smplx_pose(&local);
        assert!((body[3] - Vec3::new(0.0, 0.5, 0.0)).length() < 1e-6);
    }
}
