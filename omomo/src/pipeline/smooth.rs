//! Temporal clean-up of the decoded body before it becomes a motion.
//!
//! The denoisers predict every frame of a window jointly, but nothing in the
//! reference architecture forces consecutive frames to agree, and a small,
//! briefly trained model leaves frame-to-frame jitter and one- or two-frame
//! spikes (measured on the default model: pelvis steps of 5 cm per frame
//! at the median, 24 cm at the 95th percentile, on clips whose ground truth
//! moves about 1 cm per frame). Real human motion has almost no energy above
//! ~6 Hz at 30 fps, so the pipeline removes it:
//!
//! - points (pelvis trajectory, palm targets): a 5-frame running median per
//!   coordinate, which deletes spikes of up to two frames without blurring
//!   steps, then a Gaussian of σ = [`SIGMA_FRAMES`];
//! - rotations: the same Gaussian as a normalised weighted quaternion
//!   average, every neighbour first brought into the centre frame's
//!   hemisphere.
//!
//! Windows are shortened at the clip ends (no padding values are invented).

use glam::{Quat, Vec3};
use std::ops::{Add, Div, Mul};

/// Standard deviation of the Gaussian, frames (≈ 67 ms at 30 fps).
pub const SIGMA_FRAMES: f32 = 2.0;
/// Half width of the Gaussian kernel, frames.
const RADIUS: usize = 5;
/// Half width of the running median, frames.
const MEDIAN_RADIUS: usize = 2;

fn kernel() -> [f32; 2 * RADIUS + 1] {
    std::array::from_fn(|i| gaussian_weight(i as f32 - RADIUS as f32, SIGMA_FRAMES))
}

fn gaussian_weight(frames: f32, sigma: f32) -> f32 {
    (-0.5 * (frames / sigma).powi(2)).exp()
}

/// Gaussian (σ = `sigma` frames, cut at 3σ, renormalised at the ends) of a
/// trajectory (points or plain values), without the median.
pub fn gaussian<T>(values: &[T], sigma: f32) -> Vec<T>
where
    T: Copy + Default + Add<Output = T> + Mul<f32, Output = T> + Div<f32, Output = T>,
{
    let n = values.len();
    let radius = (3.0 * sigma) as usize;
    (0..n)
        .map(|t| {
            let (mut sum, mut weight) = (T::default(), 0.0);
            for s in neighbours(t, radius, n) {
                let w = gaussian_weight(s.abs_diff(t) as f32, sigma);
                sum = sum + values[s] * w;
                weight += w;
            }
            sum / weight
        })
        .collect()
}

fn neighbours(t: usize, radius: usize, len: usize) -> std::ops::Range<usize> {
    t.saturating_sub(radius)..(t + radius + 1).min(len)
}

/// Running median then Gaussian of a point trajectory.
pub fn smooth_points(points: &[Vec3]) -> Vec<Vec3> {
    let n = points.len();
    let median: Vec<Vec3> = (0..n)
        .map(|t| {
            let range = neighbours(t, MEDIAN_RADIUS, n);
            let mut axes = [Vec::new(), Vec::new(), Vec::new()];
            for p in &points[range] {
                for (axis, v) in axes.iter_mut().zip(p.to_array()) {
                    axis.push(v);
                }
            }
            let mid = |mut v: Vec<f32>| {
                v.sort_by(f32::total_cmp);
                let m = v.len() / 2;
                if v.len() % 2 == 1 {
                    v[m]
                } else {
                    0.5 * (v[m - 1] + v[m])
                }
            };
            let [x, y, z] = axes;
            Vec3::new(mid(x), mid(y), mid(z))
        })
        .collect();
    let k = kernel();
    (0..n)
        .map(|t| {
            let (mut sum, mut weight) = (Vec3::ZERO, 0.0);
            for s in neighbours(t, RADIUS, n) {
                let w = k[s + RADIUS - t];
                sum += median[s] * w;
                weight += w;
            }
            sum / weight
        })
        .collect()
}

/// Gaussian smoothing of per-frame rotation sets.
pub fn smooth_rotations<const N: usize>(frames: &[[Quat; N]]) -> Vec<[Quat; N]> {
    let n = frames.len();
    let k = kernel();
    (0..n)
        .map(|t| {
            std::array::from_fn(|j| {
                let centre = frames[t][j];
                let mut sum = glam::Vec4::ZERO;
                for s in neighbours(t, RADIUS, n) {
                    let q = frames[s][j];
                    let q = if q.dot(centre) < 0.0 { -q } else { q };
                    sum += glam::Vec4::from(q) * k[s + RADIUS - t];
                }
                match sum.try_normalize() {
                    Some(v) => Quat::from_vec4(v),
                    None => centre,
                }
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spike_is_removed_and_a_ramp_is_kept() {
        let mut points: Vec<Vec3> = (0..40)
            .map(|t| Vec3::new(0.01 * t as f32, 0.0, 1.0))
            .collect();
        points[20].y = 0.5;
        points[21].y = 0.45;
        let smooth = smooth_points(&points);
        assert!(
            smooth.iter().all(|p| p.y.abs() < 1e-6),
            "two-frame spike gone"
        );
        // Away from the ends, where the windows are whole and symmetric.
        for (t, p) in smooth.iter().enumerate().take(33).skip(7) {
            assert!((p.x - 0.01 * t as f32).abs() < 1e-5, "ramp kept at {t}");
            assert!((p.z - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn a_step_becomes_a_symmetric_ramp_over_three_sigma() {
        let points: Vec<Vec3> = (0..60)
            .map(|t| Vec3::splat(if t < 30 { 0.0 } else { 1.0 }))
            .collect();
        let smooth = gaussian(&points, 4.0);
        assert_eq!(smooth.len(), 60);
        // Untouched beyond 3σ of the step, halfway at it, and symmetric.
        assert_eq!(smooth[17], Vec3::ZERO);
        assert_eq!(smooth[42], Vec3::ONE);
        for k in 0..12 {
            let (below, above) = (smooth[29 - k].x, smooth[30 + k].x);
            assert!((below + above - 1.0).abs() < 1e-5, "{k}: {below} {above}");
            assert!(below < smooth[30 - k].x || k == 0);
        }
    }

    #[test]
    fn rotations_are_averaged_across_the_double_cover() {
        let q = Quat::from_rotation_x(0.3);
        let frames: Vec<[Quat; 1]> = (0..9).map(|t| [if t % 2 == 0 { q } else { -q }]).collect();
        for r in smooth_rotations(&frames) {
            assert!(r[0].dot(q).abs() > 1.0 - 1e-6, "{:?}", r[0]);
        }
    }

    #[test]
    fn jitter_shrinks() {
        let noisy: Vec<Vec3> = (0..200)
            .map(|t| Vec3::new(if t % 2 == 0 { 0.05 } else { -0.05 }, 0.0, 0.0))
            .collect();
        let smooth = smooth_points(&noisy);
        assert!(smooth[10..190].iter().all(|p| p.x.abs() < 0.01));
    }
}
