//! Seam easing between consecutive windows.
//!
//! Window `k > 0` is sampled with its leading overlap fixed to what the
//! earlier windows produced (replacement inpainting), so the overlap itself
//! matches; but nothing forces the first *free* frame to continue from the
//! last fixed one, and a model that was never trained with inpainting can
//! jump there (measured: up to 0.6 m of pelvis in one frame on the small
//! default model). This module removes that jump: the part of the step at
//! the seam that exceeds the motion's own velocity is subtracted from the
//! free frames with a weight that falls linearly from 1 to 0 over
//! [`EASE_FRAMES`], so the new window's trajectory is joined smoothly and
//! followed exactly from then on.

use glam::{Quat, Vec3};

/// Frames over which a seam correction fades out (2 s at 30 fps): a 0.6 m
/// jump becomes 0.3 m/s of extra motion instead of a teleport.
pub const EASE_FRAMES: usize = 60;

/// Steps of the fixed frames the seam velocity is averaged over.
const VELOCITY_FRAMES: usize = 6;

/// Weight of the correction `i` frames after the seam.
fn weight(i: usize) -> f32 {
    1.0 - (i as f32 / EASE_FRAMES as f32).min(1.0)
}

/// Eases the jump at local frame `seam` (the first free frame; frames
/// before `seam` are the fixed ones) of per-frame point sets.
/// Does nothing when there are fewer than two fixed or no free frames.
pub fn ease_points<const N: usize>(frames: &mut [[Vec3; N]], seam: usize) {
    if seam < 2 || seam >= frames.len() {
        return;
    }
    // The velocity the fixed frames were moving at, averaged over up to
    // VELOCITY_FRAMES steps: raw predictions jitter from frame to frame, and
    // extrapolating one noisy step would add a spike of its own.
    let span = (seam - 1).min(VELOCITY_FRAMES);
    let (a, b, c) = (frames[seam - 1 - span], frames[seam - 1], frames[seam]);
    let jump: [Vec3; N] = std::array::from_fn(|j| c[j] - (b[j] + (b[j] - a[j]) / span as f32));
    for (i, frame) in frames[seam..].iter_mut().enumerate() {
        let w = weight(i);
        if w <= 0.0 {
            break;
        }
        for (p, d) in frame.iter_mut().zip(&jump) {
            *p -= *d * w;
        }
    }
}

/// [`ease_points`] for single points (palm trajectories).
pub fn ease_point_track(track: &mut [Vec3], seam: usize) {
    let mut wrapped: Vec<[Vec3; 1]> = track.iter().map(|p| [*p]).collect();
    ease_points(&mut wrapped, seam);
    for (p, w) in track.iter_mut().zip(wrapped) {
        *p = w[0];
    }
}

/// Eases the jump at `seam` of per-frame global rotations: the rotation
/// that takes the first free frame onto the last fixed one is applied
/// fully at the seam and faded out with slerp.
pub fn ease_rotations<const N: usize>(frames: &mut [[Quat; N]], seam: usize) {
    if seam < 1 || seam >= frames.len() {
        return;
    }
    let (fixed, free) = (frames[seam - 1], frames[seam]);
    let delta: [Quat; N] = std::array::from_fn(|j| {
        let d = (fixed[j] * free[j].inverse()).normalize();
        // Shortest way round.
        if d.w < 0.0 { -d } else { d }
    });
    for (i, frame) in frames[seam..].iter_mut().enumerate() {
        let w = weight(i);
        if w <= 0.0 {
            break;
        }
        for (q, d) in frame.iter_mut().zip(&delta) {
            *q = (Quat::IDENTITY.slerp(*d, w) * *q).normalize();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_jump_at_the_seam_becomes_the_motions_own_velocity() {
        // Moving at 1 cm/frame, then a 50 cm jump at frame 10.
        let mut frames: Vec<[Vec3; 1]> = (0..100)
            .map(|t| {
                let jump = if t >= 10 { 0.5 } else { 0.0 };
                [Vec3::new(0.01 * t as f32 + jump, 0.0, 0.0)]
            })
            .collect();
        ease_points(&mut frames, 10);
        let steps: Vec<f32> = frames
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).length())
            .collect();
        let worst = steps.iter().copied().fold(0.0, f32::max);
        assert!(worst < 0.02, "largest step after easing {worst}");
        // The fixed frames are untouched and the free ones rejoin the
        // window's own trajectory once the easing is over.
        assert!((frames[9][0].x - 0.09).abs() < 1e-6);
        assert!((frames[90][0].x - 1.4).abs() < 1e-5);
    }

    #[test]
    fn a_rotation_jump_is_faded_out() {
        let turn = Quat::from_rotation_z(1.0);
        let mut frames: Vec<[Quat; 1]> = (0..80)
            .map(|t| [if t >= 5 { turn } else { Quat::IDENTITY }])
            .collect();
        ease_rotations(&mut frames, 5);
        assert!(frames[5][0].angle_between(Quat::IDENTITY) < 1e-4);
        let worst = frames
            .windows(2)
            .map(|w| w[0][0].angle_between(w[1][0]))
            .fold(0.0, f32::max);
        assert!(worst < 1.0 / EASE_FRAMES as f32 + 1e-3, "{worst}");
        assert!(frames[70][0].angle_between(turn) < 1e-4);
    }

    #[test]
    fn too_little_context_leaves_frames_alone() {
        let mut frames = vec![[Vec3::ONE; 2]; 3];
        ease_points(&mut frames, 1);
        ease_points(&mut frames, 3);
        assert!(frames.iter().all(|f| f == &[Vec3::ONE; 2]));
    }
}
