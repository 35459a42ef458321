//! Long captures: cutting a sequence into overlapping model windows and
//! putting the windows' outputs back together.
//!
//! **Plan.** The model sees 120 frames (4 s at 30 fps). A capture of `T`
//! frames becomes windows starting every `window − overlap` frames, the last
//! one aligned to the end (so its overlap with the previous window is at
//! least `overlap`, usually more). A capture shorter than a window is one
//! short window, zero-padded by the caller up to the model length (the
//! reference pads in `__getitem__`; [`WindowPlan::padding`]). Captures
//! shorter than 30 frames are refused, as the reference skips them.
//! The reference cuts training windows with stride 60 and no stitching; the
//! default overlap here is 30 frames (1 s): enough context to condition on,
//! while a 10 000-frame capture needs only ~1.33× the windows of a
//! non-overlapping cut.
//!
//! **Sequential semantics.** Windows are synthesised in order. Window `k`
//! (k ≥ 1) shares the frames `windows[k].start .. windows[k-1].end` with the
//! result so far:
//! - during sampling those frames are *known*: the sampler replaces them in
//!   `x_t` with the forward-noised known values at every step (replacement /
//!   inpainting conditioning). [`KnownPrefix`] holds the values and the mask,
//!   built in the canonical frame of the new window by [`hand_rows`] (stage
//!   1) and [`body_rows`] (stage 2);
//! - afterwards the overlap is cross-faded from the result so far to the new
//!   window with cosine weights ([`stitch`], [`stitch_positions`],
//!   [`stitch_rotations`]; rotations by slerp).
//!
//! Because every overlap is resolved against the result so far, a frame
//! covered by three windows (possible when the last, end-aligned window
//! starts close to the previous one) is still well defined.

use std::ops::Range;

use glam::{Quat, Vec3};
use motion_format::rotation::quat_to_rotation_6d;
use motion_format::{JOINT_COUNT, ROTATED_JOINT_COUNT};

use crate::canon::CanonFrame;
use crate::normalize::{HAND_DIM, JOINT_POSITION_DIM, JointStats};

/// Frames per model window in the reference.
pub const REFERENCE_WINDOW: usize = 120;
/// Default overlap between consecutive windows, frames.
pub const DEFAULT_OVERLAP: usize = 30;
/// Shortest sequence the reference uses, frames.
pub const MIN_SEQUENCE_FRAMES: usize = 30;
/// Stage-2 model vector: 72 normalised positions + 22 × 6D rotations.
pub const BODY_DIM: usize = JOINT_POSITION_DIM + ROTATED_JOINT_COUNT * 6;

/// Errors of window planning and stitching.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WindowError {
    /// The sequence is shorter than the model can use.
    #[error("sequence has {frames} frames, fewer than the {min} needed")]
    TooShort {
        /// Frames in the sequence.
        frames: usize,
        /// The minimum.
        min: usize,
    },
    /// The window length and overlap do not fit together.
    #[error(
        "overlap {overlap} must be smaller than the window length {window} (and the window at least {min})"
    )]
    BadShape {
        /// Window length asked for.
        window: usize,
        /// Overlap asked for.
        overlap: usize,
        /// Shortest allowed window.
        min: usize,
    },
    /// Per-window outputs do not match the plan.
    #[error("window {index}: {found} frames given, the plan has {expected}")]
    WindowLength {
        /// Window index.
        index: usize,
        /// Frames given.
        found: usize,
        /// Frames in the plan.
        expected: usize,
    },
    /// The number of per-window outputs does not match the plan.
    #[error("{found} window outputs given, the plan has {expected} windows")]
    WindowCount {
        /// Outputs given.
        found: usize,
        /// Windows planned.
        expected: usize,
    },
    /// Known rows do not fit a window.
    #[error("known values: {len} floats are not whole rows of {dim}, or more than {window} rows")]
    BadKnownRows {
        /// Floats given.
        len: usize,
        /// Row size.
        dim: usize,
        /// Rows in a window.
        window: usize,
    },
    /// Per-frame inputs of a row builder differ in length.
    #[error("row builder inputs differ in length: {first} and {second} frames")]
    LengthMismatch {
        /// Frames of the first input.
        first: usize,
        /// Frames of the second input.
        second: usize,
    },
}

/// Overlapping windows over a sequence.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WindowPlan {
    /// Frame ranges in sequence order; consecutive ones overlap by at least
    /// `overlap`, the first starts at 0 and the last ends at `total_frames`.
    pub windows: Vec<Range<usize>>,
    /// Model window length, frames.
    pub window_len: usize,
    /// Minimum overlap between consecutive windows, frames.
    pub overlap: usize,
    /// Frames in the sequence.
    pub total_frames: usize,
}

impl WindowPlan {
    /// The plan with the reference window and the default overlap.
    pub fn with_defaults(total_frames: usize) -> Result<Self, WindowError> {
        Self::new(total_frames, REFERENCE_WINDOW, DEFAULT_OVERLAP)
    }

    /// Windows of `window_len` frames overlapping by at least `overlap`.
    pub fn new(
        total_frames: usize,
        window_len: usize,
        overlap: usize,
    ) -> Result<Self, WindowError> {
        if window_len < MIN_SEQUENCE_FRAMES || overlap >= window_len {
            return Err(WindowError::BadShape {
                window: window_len,
                overlap,
                min: MIN_SEQUENCE_FRAMES,
            });
        }
        if total_frames < MIN_SEQUENCE_FRAMES {
            return Err(WindowError::TooShort {
                frames: total_frames,
                min: MIN_SEQUENCE_FRAMES,
            });
        }
        let mut windows = Vec::new();
        if total_frames <= window_len {
            windows.push(0..total_frames);
        } else {
            let stride = window_len - overlap;
            let mut start = 0;
            loop {
                if start + window_len >= total_frames {
                    windows.push(total_frames - window_len..total_frames);
                    break;
                }
                windows.push(start..start + window_len);
                start += stride;
            }
        }
        Ok(Self {
            windows,
            window_len,
            overlap,
            total_frames,
        })
    }

    /// Zero frames the caller appends to window `k` to reach the model
    /// length (non-zero only for a sequence shorter than one window).
    pub fn padding(&self, k: usize) -> usize {
        self.windows
            .get(k)
            .map_or(0, |w| self.window_len.saturating_sub(w.len()))
    }

    /// Frames of window `k` already synthesised by earlier windows, as a
    /// sequence range (`windows[k].start .. windows[k-1].end`); empty for
    /// the first window.
    pub fn known_range(&self, k: usize) -> Range<usize> {
        match (
            k.checked_sub(1).and_then(|p| self.windows.get(p)),
            self.windows.get(k),
        ) {
            (Some(prev), Some(this)) => this.start..prev.end.max(this.start),
            (_, Some(this)) => this.start..this.start,
            _ => 0..0,
        }
    }
}

/// Known leading frames of a window for replacement conditioning.
#[derive(Debug, Clone, PartialEq)]
pub struct KnownPrefix {
    /// Rows (frames) of the model window.
    pub window_frames: usize,
    /// Leading rows that are known.
    pub known_frames: usize,
    /// Values per row.
    pub dim: usize,
    /// Known values, zero past `known_frames`. `[window_frames, dim]`
    pub values: Vec<f32>,
    /// 1 where known, 0 elsewhere. `[window_frames, dim]`
    pub mask: Vec<f32>,
}

impl KnownPrefix {
    /// From `rows` (`[known, dim]`, model space, canonical frame of the
    /// window), for a model window of `window_frames`.
    pub fn from_rows(rows: &[f32], dim: usize, window_frames: usize) -> Result<Self, WindowError> {
        let bad = WindowError::BadKnownRows {
            len: rows.len(),
            dim,
            window: window_frames,
        };
        if dim == 0 || !rows.len().is_multiple_of(dim) || rows.len() / dim > window_frames {
            return Err(bad);
        }
        let known_frames = rows.len() / dim;
        let mut values = vec![0.0; window_frames * dim];
        values[..rows.len()].copy_from_slice(rows);
        let mut mask = vec![0.0; window_frames * dim];
        mask[..rows.len()].fill(1.0);
        Ok(Self {
            window_frames,
            known_frames,
            dim,
            values,
            mask,
        })
    }
}

/// Stage-1 rows of known palms: world positions → the canonical frame of the
/// new window → normalised hands. Returns `[frames, 6]`.
pub fn hand_rows(
    left_world: &[Vec3],
    right_world: &[Vec3],
    frame: &CanonFrame,
    stats: &JointStats,
) -> Result<Vec<f32>, WindowError> {
    if left_world.len() != right_world.len() {
        return Err(WindowError::LengthMismatch {
            first: left_world.len(),
            second: right_world.len(),
        });
    }
    let to_c = frame.to_canonical();
    let mut rows = Vec::with_capacity(left_world.len() * HAND_DIM);
    for (l, r) in left_world.iter().zip(right_world) {
        rows.extend_from_slice(&stats.normalize_hands(to_c.point(*l), to_c.point(*r)));
    }
    Ok(rows)
}

/// Stage-2 rows of a known body: world joint positions and global rotations
/// → the canonical frame of the new window → `[normalised positions (72) |
/// 6D global rotations (132)]`, the reference's 204-D layout. Returns
/// `[frames, 204]`.
pub fn body_rows(
    joints_world: &[[Vec3; JOINT_COUNT]],
    rotations_world: &[[Quat; ROTATED_JOINT_COUNT]],
    frame: &CanonFrame,
    stats: &JointStats,
) -> Result<Vec<f32>, WindowError> {
    if joints_world.len() != rotations_world.len() {
        return Err(WindowError::LengthMismatch {
            first: joints_world.len(),
            second: rotations_world.len(),
        });
    }
    let to_c = frame.to_canonical();
    let mut rows = Vec::with_capacity(joints_world.len() * BODY_DIM);
    for (joints, rotations) in joints_world.iter().zip(rotations_world) {
        let canonical: [Vec3; JOINT_COUNT] = std::array::from_fn(|j| to_c.point(joints[j]));
        rows.extend_from_slice(&stats.normalize(&canonical));
        for q in rotations {
            rows.extend_from_slice(&quat_to_rotation_6d(to_c.rotation(*q)));
        }
    }
    Ok(rows)
}

/// Weight of the newer window at position `i` of an overlap of `len`
/// frames: a cosine ramp strictly between 0 and 1.
pub fn crossfade_weight(i: usize, len: usize) -> f32 {
    let x = (i + 1) as f32 / (len + 1) as f32;
    0.5 - 0.5 * (std::f32::consts::PI * x).cos()
}

/// Puts per-window outputs (each exactly its window's real frames, no
/// padding) into one sequence, blending every overlap from the result so far
/// to the newer window with `blend(old, new, weight_of_new)`.
pub fn stitch<T: Clone>(
    plan: &WindowPlan,
    outputs: &[Vec<T>],
    blend: impl Fn(&T, &T, f32) -> T,
) -> Result<Vec<T>, WindowError> {
    if outputs.len() != plan.windows.len() {
        return Err(WindowError::WindowCount {
            found: outputs.len(),
            expected: plan.windows.len(),
        });
    }
    for (index, (range, out)) in plan.windows.iter().zip(outputs).enumerate() {
        if out.len() != range.len() {
            return Err(WindowError::WindowLength {
                index,
                found: out.len(),
                expected: range.len(),
            });
        }
    }
    let mut result: Vec<T> = Vec::with_capacity(plan.total_frames);
    for (k, (range, out)) in plan.windows.iter().zip(outputs).enumerate() {
        let known = plan.known_range(k);
        for (i, t) in known.clone().enumerate() {
            let w = crossfade_weight(i, known.len());
            result[t] = blend(&result[t], &out[t - range.start], w);
        }
        result.extend_from_slice(&out[known.end - range.start..]);
    }
    Ok(result)
}

/// [`stitch`] for per-frame joint positions (linear blend).
pub fn stitch_positions<const N: usize>(
    plan: &WindowPlan,
    outputs: &[Vec<[Vec3; N]>],
) -> Result<Vec<[Vec3; N]>, WindowError> {
    stitch(plan, outputs, |a, b, w| {
        std::array::from_fn(|j| a[j].lerp(b[j], w))
    })
}

/// [`stitch`] for per-frame global rotations (shortest-path slerp).
pub fn stitch_rotations<const N: usize>(
    plan: &WindowPlan,
    outputs: &[Vec<[Quat; N]>],
) -> Result<Vec<[Quat; N]>, WindowError> {
    stitch(plan, outputs, |a, b, w| {
        std::array::from_fn(|j| a[j].slerp(b[j], w))
    })
}
