//! Training windows: sequences cut, canonicalised and turned into the
//! vectors both denoisers learn, exactly as synthesis will present them.
//!
//! - Cut: 120-frame windows every 60 frames; the last window is truncated
//!   at the sequence end and windows shorter than 30 frames are dropped
//!   (`cal_normalize_data_input` in the reference). Short windows are
//!   zero-padded with a frame mask.
//! - Canonical frame: [`CanonFrame::from_object`] on the window's first
//!   object pose and the mesh's rest centroid — the inference convention of
//!   this crate (see `canon.rs`), since synthesis only knows the object.
//! - Stage-2 vector (204): min–max normalised canonical joint positions (72)
//!   ‖ global rotations in pytorch3d 6D (132), in the SMPL rest convention
//!   like the reference (`g_smpl = g · SMPL_TO_INTERNAL`; the pipeline
//!   converts back). Stage-1 vector (6): dims
//!   66..72 of it (the palms).
//! - Stage-1 condition: `[centroid (3) ‖ BPS deltas (3072)]` of the moved
//!   mesh in the canonical frame ([`crate::bps`]).

use glam::{Quat, Vec3};
use motion_format::rotation::SMPL_TO_INTERNAL;
use motion_format::{JOINT_COUNT, ROTATED_JOINT_COUNT};
use rayon::prelude::*;

use crate::bps::{BpsBasis, BpsEncoder};
use crate::canon::{CanonFrame, CanonHeading};
use crate::normalize::{HAND_DIMS, JOINT_POSITION_DIM, JointStats};

use super::TrainError;

/// Frames per training window.
pub const WINDOW: usize = 120;
/// Stride between window starts.
pub const STRIDE: usize = 60;
/// Windows shorter than this are dropped.
pub const MIN_WINDOW: usize = 30;
/// Width of the stage-2 motion vector.
pub const BODY_DIM: usize = JOINT_POSITION_DIM + ROTATED_JOINT_COUNT * 6;

/// One sequence as the trainer needs it (any source: the generator, a
/// dataset folder, converted captures).
#[derive(Debug, Clone)]
pub struct TrainSequence {
    /// World joint positions per frame.
    pub joints: Vec<[Vec3; JOINT_COUNT]>,
    /// World global joint rotations per frame.
    pub rotations: Vec<[Quat; ROTATED_JOINT_COUNT]>,
    /// Object-to-world pose per frame.
    pub object: Vec<(Quat, Vec3)>,
    /// Object mesh vertices, object frame.
    pub vertices: Vec<Vec3>,
}

impl TrainSequence {
    /// From a motion with its object (generator output or a loaded file).
    pub fn from_motion(motion: &motion_format::HumanMotion) -> Option<Self> {
        let object = motion.object.as_ref()?;
        Some(Self {
            joints: motion.joint_positions.clone(),
            rotations: motion.global_rotations.clone(),
            object: object
                .rotations
                .iter()
                .copied()
                .zip(object.translations.iter().copied())
                .collect(),
            vertices: object.vertices.clone(),
        })
    }
}

/// One canonical window (unnormalised; normalisation needs the statistics
/// of the whole training split).
#[derive(Debug, Clone)]
pub struct CanonWindow {
    /// Real frames (≤ [`WINDOW`]).
    pub len: usize,
    /// Canonical joint positions, `len` frames.
    pub joints: Vec<[Vec3; JOINT_COUNT]>,
    /// 6D global rotations, `len × 132`.
    pub rot6d: Vec<f32>,
    /// Object centroid per frame (canonical), `len`; empty without BPS.
    pub centroids: Vec<Vec3>,
    /// BPS deltas, `len × 3072`; emptied once encoded (see
    /// [`super::TrainData`]).
    pub bps: Vec<f32>,
}

/// Window start frames of a sequence of `frames` frames.
pub fn window_starts(frames: usize) -> Vec<(usize, usize)> {
    (0..frames)
        .step_by(STRIDE)
        .map(|start| (start, (start + WINDOW).min(frames)))
        .filter(|(start, end)| end - start >= MIN_WINDOW)
        .collect()
}

fn cut(
    seq: &TrainSequence,
    basis: &BpsBasis,
    (start, end): (usize, usize),
    with_bps: bool,
    heading: CanonHeading,
) -> Result<CanonWindow, TrainError> {
    let encoder = BpsEncoder::new(basis, &seq.vertices)?;
    let frame = CanonFrame::for_window(
        heading,
        &seq.object[start..end],
        encoder.rest_centroid(),
        glam::Vec2::ZERO,
    )
    .ok_or_else(|| TrainError::Data {
        reason: format!("empty window {start}..{end}"),
    })?;
    let to = frame.to_canonical();
    let mut joints = seq.joints[start..end].to_vec();
    to.joint_frames_in_place(&mut joints);
    let mut rotations = seq.rotations[start..end].to_vec();
    to.rotation_frames_in_place(&mut rotations);
    // The model's rotations are in the SMPL rest convention, as the
    // reference's (and the pipeline decodes them so):
    // g_smpl = g_internal · SMPL_TO_INTERNAL.
    let rot6d = rotations
        .iter()
        .flat_map(|f| {
            f.iter().flat_map(|q| {
                motion_format::rotation::quat_to_rotation_6d((*q * SMPL_TO_INTERNAL).normalize())
            })
        })
        .collect();
    let mut poses = seq.object[start..end].to_vec();
    to.poses_in_place(&mut poses);
    let (centroids, bps) = if with_bps {
        let features = encoder.encode(&poses)?;
        (features.centroids, features.features)
    } else {
        (Vec::new(), Vec::new())
    };
    Ok(CanonWindow {
        len: end - start,
        joints,
        rot6d,
        centroids,
        bps,
    })
}

/// Cuts and canonicalises every window of every sequence (in parallel);
/// BPS features (stage 1 only, the expensive part) when `with_bps`; each
/// window's heading by the rule `heading` (the bundle records it).
pub fn canonical_windows(
    seqs: &[TrainSequence],
    basis: &BpsBasis,
    with_bps: bool,
    heading: CanonHeading,
) -> Result<Vec<CanonWindow>, TrainError> {
    for (i, s) in seqs.iter().enumerate() {
        let n = s.joints.len();
        if s.rotations.len() != n || s.object.len() != n {
            return Err(TrainError::Data {
                reason: format!(
                    "sequence {i}: {n} joint frames, {} rotation frames, {} object poses",
                    s.rotations.len(),
                    s.object.len()
                ),
            });
        }
    }
    let jobs: Vec<(usize, (usize, usize))> = seqs
        .iter()
        .enumerate()
        .flat_map(|(i, s)| {
            window_starts(s.joints.len())
                .into_iter()
                .map(move |w| (i, w))
        })
        .collect();
    jobs.par_iter()
        .map(|&(i, w)| cut(&seqs[i], basis, w, with_bps, heading))
        .collect()
}

/// Min–max statistics over the real frames of `windows`.
pub fn joint_stats(windows: &[CanonWindow]) -> Result<JointStats, TrainError> {
    Ok(JointStats::from_windows(
        windows.iter().map(|w| w.joints.as_slice()),
    )?)
}

/// The stage-2 target of a window, zero-padded: `[WINDOW × 204]`.
pub fn body_vector(w: &CanonWindow, stats: &JointStats) -> Vec<f32> {
    let mut out = vec![0.0; WINDOW * BODY_DIM];
    for t in 0..w.len {
        let row = &mut out[t * BODY_DIM..(t + 1) * BODY_DIM];
        row[..JOINT_POSITION_DIM].copy_from_slice(&stats.normalize(&w.joints[t]));
        row[JOINT_POSITION_DIM..].copy_from_slice(&w.rot6d[t * 132..(t + 1) * 132]);
    }
    out
}

/// The stage-1 target of a window, zero-padded: `[WINDOW × 6]`.
pub fn hand_vector(w: &CanonWindow, stats: &JointStats) -> Vec<f32> {
    let mut out = vec![0.0; WINDOW * 6];
    for t in 0..w.len {
        let n = stats.normalize(&w.joints[t]);
        out[t * 6..(t + 1) * 6].copy_from_slice(&n[HAND_DIMS]);
    }
    out
}

/// The raw stage-1 condition of a window, zero-padded: `[WINDOW × 3075]`.
pub fn object_condition(w: &CanonWindow) -> Vec<f32> {
    let dim = 3 + w.bps.len() / w.len.max(1);
    let mut out = vec![0.0; WINDOW * dim];
    for t in 0..w.len {
        let row = &mut out[t * dim..(t + 1) * dim];
        row[..3].copy_from_slice(&w.centroids[t].to_array());
        row[3..].copy_from_slice(&w.bps[t * (dim - 3)..(t + 1) * (dim - 3)]);
    }
    out
}

/// The frame mask of a window: 1 for real frames, 0 for padding.
pub fn frame_mask(w: &CanonWindow) -> Vec<f32> {
    (0..WINDOW)
        .map(|t| if t < w.len { 1.0 } else { 0.0 })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_follow_the_reference_stride_and_tail_rules() {
        assert_eq!(window_starts(120), vec![(0, 120), (60, 120)]);
        // 185 frames: the window at 180 is 5 frames long and dropped.
        assert_eq!(window_starts(185), vec![(0, 120), (60, 180), (120, 185)]);
        assert_eq!(
            window_starts(230),
            vec![(0, 120), (60, 180), (120, 230), (180, 230)]
        );
        assert_eq!(window_starts(29), vec![]);
        assert_eq!(window_starts(45), vec![(0, 45)]);
    }
}
