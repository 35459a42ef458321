//! Foot planting: a foot that stands on the floor stays where it stands.
//!
//! The body stage predicts each frame's pose on its own terms, so a foot
//! that should be planted drifts a little from frame to frame (foot
//! sliding). After stitching, each foot's stance spans are found (ankle
//! and toe near the floor and slow), the ankle is held at its mean
//! horizontal position over the span (its height as predicted) and the
//! foot at its mean orientation (so the toe stays put too), and the leg is
//! bent by two-bone IK (hip → knee → ankle, knee towards where it was) to
//! put it there. Corrections ease
//! in and out over a few frames, so nothing jumps. Only leg rotations
//! change; the pelvis trajectory is left alone.

use glam::{Quat, Vec2, Vec3};
use motion_format::{ROTATED_JOINT_COUNT, Skeleton};

use crate::data::kin::{Pose, two_bone_ik};

/// Hip → knee → ankle, and the toe joint, of the left and right leg.
const LEGS: [([usize; 3], usize); 2] = [([1, 4, 7], 10), ([2, 5, 8], 11)];

/// A foot may stand when its ankle is this close to the floor, metres
/// (the foot-sliding metric's ankle band)...
const ANKLE_HEIGHT: f32 = 0.10;
/// ...its toe this close...
const TOE_HEIGHT: f32 = 0.06;
/// ...and its ankle moves less than this per frame, metres (0.9 m/s).
const STANCE_STEP: f32 = 0.05;
/// Stance spans shorter than this are not planted, frames.
const MIN_STANCE: usize = 3;
/// Gaps shorter than this between two stance spans are closed, frames.
const MIN_GAP: usize = 3;
/// Frames over which a correction eases in and out.
const EASE: usize = 5;

/// `rotations` with every standing foot planted; `roots` are the pelvis
/// positions per frame.
pub(super) fn plant_feet(
    skeleton: &Skeleton,
    roots: &[Vec3],
    rotations: Vec<[Quat; ROTATED_JOINT_COUNT]>,
) -> Vec<[Quat; ROTATED_JOINT_COUNT]> {
    let n = rotations.len().min(roots.len());
    if n < MIN_STANCE {
        return rotations;
    }
    let positions: Vec<_> = (0..n)
        .map(|t| skeleton.positions_from_global(roots[t], &rotations[t]))
        .collect();
    let floor = floor_height(
        &positions
            .iter()
            .map(|p| p[10].z.min(p[11].z))
            .collect::<Vec<_>>(),
    );
    // Per leg: the horizontal correction of its ankle and the foot
    // orientation to blend towards, per frame.
    let corrections: Vec<Vec<Correction>> = LEGS
        .iter()
        .map(|&([_, _, ankle], toe)| {
            let ankles: Vec<Vec3> = positions.iter().map(|p| p[ankle]).collect();
            let toes: Vec<Vec3> = positions.iter().map(|p| p[toe]).collect();
            let feet: Vec<Quat> = rotations[..n].iter().map(|r| r[ankle]).collect();
            corrections(&ankles, &feet, &stance_spans(&ankles, &toes, floor))
        })
        .collect();
    let mut out = rotations;
    for t in 0..n {
        let mut pose = Pose {
            root: roots[t],
            global: out[t],
        };
        for (leg, &(chain, _)) in LEGS.iter().enumerate() {
            let c = corrections[leg][t];
            if c.weight <= 0.0 {
                continue;
            }
            let now = skeleton.positions_from_global(pose.root, &pose.global);
            let target = now[chain[2]] + c.shift.extend(0.0);
            // The foot's orientation first: IK keeps the end joint's.
            pose.global[chain[2]] = pose.global[chain[2]].slerp(c.foot, c.weight).normalize();
            two_bone_ik(skeleton, &mut pose, chain, target, now[chain[1]]);
        }
        out[t] = pose.global;
    }
    out
}

/// The floor under the feet: a low percentile of the lowest toe height per
/// frame (robust to a few frames where a foot dips below it).
fn floor_height(lowest: &[f32]) -> f32 {
    let mut sorted: Vec<f32> = lowest.iter().copied().filter(|z| z.is_finite()).collect();
    if sorted.is_empty() {
        return 0.0;
    }
    sorted.sort_by(f32::total_cmp);
    sorted[sorted.len() / 10]
}

/// Stance spans `[start, end)` of one foot.
fn stance_spans(ankles: &[Vec3], toes: &[Vec3], floor: f32) -> Vec<(usize, usize)> {
    let n = ankles.len();
    let standing: Vec<bool> = (0..n)
        .map(|t| {
            let step = if t + 1 < n {
                (ankles[t + 1] - ankles[t]).truncate().length()
            } else {
                (ankles[t] - ankles[t.saturating_sub(1)])
                    .truncate()
                    .length()
            };
            ankles[t].z - floor < ANKLE_HEIGHT
                && toes[t].z - floor < TOE_HEIGHT
                && step < STANCE_STEP
        })
        .collect();
    let mut spans: Vec<(usize, usize)> = Vec::new();
    let mut t = 0;
    while t < n {
        if !standing[t] {
            t += 1;
            continue;
        }
        let start = t;
        while t < n && standing[t] {
            t += 1;
        }
        match spans.last_mut() {
            Some(last) if start - last.1 < MIN_GAP => last.1 = t,
            _ => spans.push((start, t)),
        }
    }
    spans.retain(|(s, e)| e - s >= MIN_STANCE);
    spans
}

/// What planting does to one foot at one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Correction {
    /// Horizontal move of the ankle, metres.
    shift: Vec2,
    /// Global rotation the foot is blended towards...
    foot: Quat,
    /// ...by this much (0: untouched, 1: planted).
    weight: f32,
}

impl Correction {
    const NONE: Self = Self {
        shift: Vec2::ZERO,
        foot: Quat::IDENTITY,
        weight: 0.0,
    };
}

/// Per frame, the move that holds the ankle at its span's mean position and
/// the foot at its mean orientation, eased in before and out after each
/// span.
fn corrections(ankles: &[Vec3], feet: &[Quat], spans: &[(usize, usize)]) -> Vec<Correction> {
    let n = ankles.len();
    let mut out = vec![Correction::NONE; n];
    for (i, &(start, end)) in spans.iter().enumerate() {
        let anchor =
            (start..end).map(|t| ankles[t].truncate()).sum::<Vec2>() / (end - start) as f32;
        let foot = mean_rotation(&feet[start..end]);
        for t in start..end {
            out[t] = Correction {
                shift: anchor - ankles[t].truncate(),
                foot,
                weight: 1.0,
            };
        }
        let previous_end = if i == 0 { 0 } else { spans[i - 1].1 };
        let next_start = spans.get(i + 1).map_or(n, |s| s.0);
        let (first, last) = (out[start].shift, out[end - 1].shift);
        let ease_in = EASE.min(start - previous_end);
        for k in 0..ease_in {
            let w = smoothstep((k + 1) as f32 / (ease_in + 1) as f32);
            out[start - ease_in + k] = Correction {
                shift: w * first,
                foot,
                weight: w,
            };
        }
        let ease_out = EASE.min(next_start - end);
        for k in 0..ease_out {
            let w = 1.0 - smoothstep((k + 1) as f32 / (ease_out + 1) as f32);
            out[end + k] = Correction {
                shift: w * last,
                foot,
                weight: w,
            };
        }
    }
    out
}

/// The normalised sum of `rotations`, each flipped into the first one's
/// hemisphere (close to the true mean for rotations this close together).
fn mean_rotation(rotations: &[Quat]) -> Quat {
    let Some(&first) = rotations.first() else {
        return Quat::IDENTITY;
    };
    let sum = rotations.iter().fold(glam::Vec4::ZERO, |acc, q| {
        let v = glam::Vec4::from(*q);
        if v.dot(glam::Vec4::from(first)) < 0.0 {
            acc - v
        } else {
            acc + v
        }
    });
    sum.try_normalize().map_or(first, Quat::from_vec4)
}

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::metrics::foot_sliding;

    /// A person standing still while the whole body glides 1 cm a frame
    /// (both feet skate), then stepping up onto nothing (feet in the air).
    fn gliding() -> (Skeleton, Vec<Vec3>, Vec<[Quat; ROTATED_JOINT_COUNT]>) {
        let skeleton = Skeleton::default_body();
        let rest = skeleton.rest_positions();
        let standing_height = rest[0].z - rest[10].z.min(rest[11].z);
        let roots: Vec<Vec3> = (0..60)
            .map(|t| {
                let lift = if t >= 40 { 0.3 } else { 0.0 };
                Vec3::new(0.01 * t as f32, 0.0, standing_height + lift)
            })
            .collect();
        (
            skeleton,
            roots,
            vec![[Quat::IDENTITY; ROTATED_JOINT_COUNT]; 60],
        )
    }

    #[test]
    fn standing_feet_stop_sliding_and_lifted_feet_are_left_alone() {
        let (skeleton, roots, rotations) = gliding();
        let before: Vec<_> = (0..60)
            .map(|t| skeleton.positions_from_global(roots[t], &rotations[t]))
            .collect();
        let planted = plant_feet(&skeleton, &roots, rotations.clone());
        let after: Vec<_> = (0..60)
            .map(|t| skeleton.positions_from_global(roots[t], &planted[t]))
            .collect();
        let (fs_before, fs_after) = (foot_sliding(&before), foot_sliding(&after));
        assert!(
            fs_after < 0.3 * fs_before,
            "foot sliding {fs_before} → {fs_after}"
        );
        // While standing, the ankles hold still (inside the span, away from
        // the eases).
        for ankle in [7, 8] {
            let drift = (after[30][ankle] - after[10][ankle]).truncate().length();
            assert!(drift < 0.01, "ankle {ankle} drifted {drift} m");
        }
        // In the air, nothing changes.
        for t in 48..60 {
            assert_eq!(planted[t], rotations[t], "frame {t}");
        }
        // Bone lengths are kept: only rotations changed.
        assert!(
            (after[20][7] - after[20][4]).length() - (before[20][7] - before[20][4]).length()
                < 1e-4
        );
    }
}
