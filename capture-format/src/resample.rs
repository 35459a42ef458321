//! Resampling one gap-free run of timed poses to a fixed rate.
//!
//! This module owns pose interpolation: spherical interpolation of the
//! rotation on the shorter arc (the second quaternion is negated when the two
//! lie in opposite hemispheres) and linear interpolation of the translation,
//! which reproduces motion with constant linear and angular velocity exactly.
//! It never sees gaps: callers split a track into segments first (arkit spec
//! §12 — never interpolate across a gap or a jump).

use crate::geometry::RigidPose;

/// Interpolates from `a` (at `alpha = 0`) to `b` (at `alpha = 1`): slerp on
/// the same hemisphere, lerp of the translation.
pub fn interpolate(a: &RigidPose, b: &RigidPose, alpha: f64) -> RigidPose {
    let end = if a.rotation.dot(b.rotation) < 0.0 {
        -b.rotation
    } else {
        b.rotation
    };
    RigidPose {
        rotation: a.rotation.slerp(end, alpha).normalize(),
        translation: a.translation.lerp(b.translation, alpha),
    }
}

/// Number of frames at `fps` from `start_s` up to and including `end_s`.
/// A 1e-9 s tolerance keeps a sample that lands on `end_s` up to rounding.
pub fn frame_count(start_s: f64, end_s: f64, fps: f64) -> usize {
    let span = end_s - start_s;
    if span.is_nan() || span < 0.0 || fps.is_nan() || fps <= 0.0 {
        return 0;
    }
    // Finite and non-negative here, so the cast only truncates.
    (span * fps + 1e-9).floor() as usize + 1
}

/// Resamples poses given at strictly increasing `times_s` to
/// `times_s[0] + k / fps` for every `k` up to the last time. Output
/// quaternions are kept in one hemisphere from frame to frame.
///
/// `times_s` and `poses` must have the same length; extra entries of the
/// longer one are ignored. Non-increasing neighbours are tolerated (the later
/// pose wins), so this never panics.
pub fn resample(times_s: &[f64], poses: &[RigidPose], fps: f64) -> Vec<RigidPose> {
    let n = times_s.len().min(poses.len());
    if n == 0 {
        return Vec::new();
    }
    let (first, last) = (times_s[0], times_s[n - 1]);
    let count = frame_count(first, last, fps);
    let mut out: Vec<RigidPose> = Vec::with_capacity(count);
    let mut i = 0;
    for k in 0..count {
        let t = first + k as f64 / fps;
        while i + 1 < n && times_s[i + 1] <= t {
            i += 1;
        }
        let pose = if i + 1 >= n {
            poses[n - 1]
        } else {
            let dt = times_s[i + 1] - times_s[i];
            let alpha = if dt > 0.0 {
                ((t - times_s[i]) / dt).clamp(0.0, 1.0)
            } else {
                1.0
            };
            interpolate(&poses[i], &poses[i + 1], alpha)
        };
        let pose = match out.last() {
            Some(prev) if prev.rotation.dot(pose.rotation) < 0.0 => {
                RigidPose::new(-pose.rotation, pose.translation)
            }
            _ => pose,
        };
        out.push(pose);
    }
    out
}

#[cfg(test)]
mod tests {
    use glam::{DQuat, DVec3};

    use super::*;

    #[test]
    fn frame_count_includes_both_ends() {
        assert_eq!(frame_count(0.0, 1.0, 30.0), 31);
        assert_eq!(frame_count(0.0, 0.999, 30.0), 30);
        assert_eq!(frame_count(2.0, 2.0, 30.0), 1);
        assert_eq!(frame_count(2.0, 1.0, 30.0), 0);
        assert_eq!(frame_count(0.0, f64::NAN, 30.0), 0);
    }

    #[test]
    fn interpolation_takes_the_short_arc() {
        let a = RigidPose::new(DQuat::from_rotation_z(0.1), DVec3::ZERO);
        // Same rotation as z(0.3), stored in the opposite hemisphere.
        let b = RigidPose::new(-DQuat::from_rotation_z(0.3), DVec3::X);
        let mid = interpolate(&a, &b, 0.5);
        assert!((mid.rotation.dot(DQuat::from_rotation_z(0.2)).abs() - 1.0).abs() < 1e-12);
        assert!((mid.translation - DVec3::X * 0.5).length() < 1e-12);
    }

    #[test]
    fn resampling_hits_source_samples_and_keeps_one_hemisphere() {
        let times = [0.0, 0.1, 0.2];
        let poses = [
            RigidPose::new(DQuat::IDENTITY, DVec3::ZERO),
            RigidPose::new(-DQuat::from_rotation_y(0.2), DVec3::Y),
            RigidPose::new(DQuat::from_rotation_y(0.4), DVec3::Y * 2.0),
        ];
        let out = resample(&times, &poses, 10.0);
        assert_eq!(out.len(), 3);
        for (o, p) in out.iter().zip(&poses) {
            assert!((o.rotation.dot(p.rotation).abs() - 1.0).abs() < 1e-12);
            assert!((o.translation - p.translation).length() < 1e-12);
        }
        assert!(
            out.windows(2)
                .all(|w| w[0].rotation.dot(w[1].rotation) >= 0.0)
        );
    }
}
