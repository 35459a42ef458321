//! Foot placement: a foot that stands on the floor stays where it stands,
//! and steps when the body leaves it behind.
//!
//! The body stage predicts each frame's pose on its own terms. Trained
//! briefly, it often moves the whole body over the floor without moving
//! the legs (the feet glide with the pelvis), and where it does step, a
//! planted foot still drifts a little from frame to frame. Both read as
//! foot sliding. After stitching, each foot near the floor is therefore
//! driven by a small state machine instead of the prediction:
//!
//! - **standing**: the ankle stays at its anchor and the foot at its
//!   orientation there;
//! - **stepping**: when the predicted foot has moved more than
//!   [`STEP_TRIGGER`] (or turned more than [`STEP_TURN`]) from the anchor
//!   and the other foot stands, the foot lifts and swings in
//!   [`SWING_FRAMES`] frames to where the prediction will be when it lands,
//!   a little further in the direction of travel ([`STEP_LEAD`]), so the
//!   body passes over it as in walking;
//! - **free**: a foot the prediction lifts off the floor (kneeling, a
//!   raised leg) follows the prediction, and stands again where it comes
//!   down.
//!
//! The leg is bent by two-bone IK (hip → knee → ankle, knee towards where
//! it was) to put the ankle there. Only leg rotations change; the pelvis
//! trajectory is left alone.

use glam::{Quat, Vec3};
use motion_format::{ROTATED_JOINT_COUNT, Skeleton};

use crate::data::kin::{Pose, two_bone_ik};

/// Hip → knee → ankle, and the toe joint, of the left and right leg.
const LEGS: [([usize; 3], usize); 2] = [([1, 4, 7], 10), ([2, 5, 8], 11)];

/// A foot is on the floor while its predicted ankle is this close to it,
/// metres (a gliding body's feet float a little above a standing height of
/// about 8 cm).
const ANKLE_HEIGHT: f32 = 0.15;
/// A standing foot steps when the prediction has left it this far behind,
/// metres (about half a short stride)...
const STEP_TRIGGER: f32 = 0.12;
/// ...or turned this far from it, radians.
const STEP_TURN: f32 = 0.5;
/// Frames of one swing (0.3 s at 30 fps).
const SWING_FRAMES: usize = 9;
/// A step lands ahead of the predicted foot by this fraction of the
/// distance the prediction moves during the swing.
const STEP_LEAD: f32 = 0.5;
/// Height of the swing arc at its middle, metres.
const SWING_LIFT: f32 = 0.08;

/// What one foot does at one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Foot {
    /// Held at an ankle position and foot rotation.
    Standing { ankle: Vec3, rotation: Quat },
    /// Swinging from one stand to the next, `k` of [`SWING_FRAMES`] done.
    Stepping {
        from: (Vec3, Quat),
        to: (Vec3, Quat),
        k: usize,
        /// Whether the foot is off the floor when it lands.
        lands_free: bool,
    },
    /// Following the prediction.
    Free,
}

/// `rotations` with the feet placed (see the module doc); `roots` are the
/// pelvis positions per frame.
pub(super) fn plant_feet(
    skeleton: &Skeleton,
    roots: &[Vec3],
    rotations: Vec<[Quat; ROTATED_JOINT_COUNT]>,
) -> Vec<[Quat; ROTATED_JOINT_COUNT]> {
    let n = rotations.len().min(roots.len());
    if n < 2 {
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
    // Per frame and leg, the predicted ankle position and foot rotation.
    let predicted_feet: Vec<[(Vec3, Quat); 2]> = (0..n)
        .map(|t| LEGS.map(|([_, _, ankle], _)| (positions[t][ankle], rotations[t][ankle])))
        .collect();
    let predicted = |t: usize, leg: usize| predicted_feet[t][leg];
    let on_floor = |p: Vec3| p.z - floor < ANKLE_HEIGHT;
    let mut feet: [Foot; 2] = std::array::from_fn(|leg| {
        let (p, q) = predicted(0, leg);
        if on_floor(p) {
            Foot::Standing {
                ankle: p,
                rotation: q,
            }
        } else {
            Foot::Free
        }
    });
    let mut out = rotations;
    for t in 0..n {
        let mut pose = Pose {
            root: roots[t],
            global: out[t],
        };
        for leg in 0..2 {
            let (p, q) = predicted(t, leg);
            let other_stands = matches!(feet[1 - leg], Foot::Standing { .. } | Foot::Free);
            feet[leg] = match feet[leg] {
                Foot::Free if on_floor(p) => Foot::Standing {
                    ankle: p,
                    rotation: q,
                },
                Foot::Free => Foot::Free,
                Foot::Standing { ankle: a, rotation } => {
                    let lifted = !on_floor(p);
                    let left_behind = (p - a).truncate().length() > STEP_TRIGGER
                        || q.angle_between(rotation) > STEP_TURN;
                    // Of two feet left behind, the one further behind goes:
                    // the left foot, decided first, yields to a right foot
                    // further behind; the right foot, decided second, may
                    // go whenever the left did not.
                    let first = match feet[1 - leg] {
                        Foot::Standing { ankle: b, .. } if leg == 0 => {
                            let other = predicted(t, 1).0;
                            (p - a).truncate().length() >= (other - b).truncate().length()
                        }
                        _ => true,
                    };
                    if lifted || (left_behind && other_stands && first) {
                        let land = (t + SWING_FRAMES).min(n - 1);
                        let (mut to, to_rotation) = predicted(land, leg);
                        let lands_free = !on_floor(to);
                        if !lands_free {
                            to += STEP_LEAD * (to - p).with_z(0.0);
                        }
                        Foot::Stepping {
                            from: (a, rotation),
                            to: (to, to_rotation),
                            k: 0,
                            lands_free,
                        }
                    } else {
                        Foot::Standing { ankle: a, rotation }
                    }
                }
                Foot::Stepping {
                    from,
                    to,
                    k,
                    lands_free,
                } => match (k + 1 < SWING_FRAMES, lands_free) {
                    (true, _) => Foot::Stepping {
                        from,
                        to,
                        k: k + 1,
                        lands_free,
                    },
                    (false, true) => Foot::Free,
                    (false, false) => Foot::Standing {
                        ankle: to.0,
                        rotation: to.1,
                    },
                },
            };
            let (target, rotation) = match feet[leg] {
                Foot::Standing { ankle, rotation } => (ankle, rotation),
                Foot::Stepping { from, to, k, .. } => swing_at(from, to, k + 1),
                Foot::Free => continue,
            };
            let chain = LEGS[leg].0;
            // The foot's orientation first: IK keeps the end joint's.
            pose.global[chain[2]] = rotation;
            two_bone_ik(skeleton, &mut pose, chain, target, positions[t][chain[1]]);
        }
        out[t] = pose.global;
    }
    out
}

/// Ankle position and foot rotation `k` frames into a swing: smoothstep
/// along the floor, a sine arc up, the rotation turned along.
fn swing_at(from: (Vec3, Quat), to: (Vec3, Quat), k: usize) -> (Vec3, Quat) {
    let x = k as f32 / SWING_FRAMES as f32;
    let s = smoothstep(x);
    let lift = SWING_LIFT * (std::f32::consts::PI * x).sin();
    (
        from.0.lerp(to.0, s) + Vec3::Z * lift,
        from.1.slerp(to.1, s).normalize(),
    )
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

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::metrics::foot_sliding;

    /// A person standing still while the whole body glides `speed` metres a
    /// frame along x (both feet skate with it) for `glide` frames, then
    /// rising 0.3 m (feet in the air) until frame `len`.
    fn gliding(
        speed: f32,
        glide: usize,
        len: usize,
    ) -> (Skeleton, Vec<Vec3>, Vec<[Quat; ROTATED_JOINT_COUNT]>) {
        let skeleton = Skeleton::default_body();
        let rest = skeleton.rest_positions();
        let standing_height = rest[0].z - rest[10].z.min(rest[11].z);
        let roots: Vec<Vec3> = (0..len)
            .map(|t| {
                let lift = if t >= glide { 0.3 } else { 0.0 };
                Vec3::new(speed * t.min(glide) as f32, 0.0, standing_height + lift)
            })
            .collect();
        (
            skeleton,
            roots,
            vec![[Quat::IDENTITY; ROTATED_JOINT_COUNT]; len],
        )
    }

    fn positions(
        skeleton: &Skeleton,
        roots: &[Vec3],
        rotations: &[[Quat; ROTATED_JOINT_COUNT]],
    ) -> Vec<[Vec3; 24]> {
        roots
            .iter()
            .zip(rotations)
            .map(|(r, g)| skeleton.positions_from_global(*r, g))
            .collect()
    }

    #[test]
    fn standing_feet_stop_sliding_and_lifted_feet_are_left_alone() {
        let (skeleton, roots, rotations) = gliding(0.01, 40, 60);
        let before = positions(&skeleton, &roots, &rotations);
        let planted = plant_feet(&skeleton, &roots, rotations.clone());
        let after = positions(&skeleton, &roots, &planted);
        let (fs_before, fs_after) = (foot_sliding(&before), foot_sliding(&after));
        assert!(
            fs_after < 0.3 * fs_before,
            "foot sliding {fs_before} → {fs_after}"
        );
        // Until the body has moved a step's trigger distance, both ankles
        // hold still (to the IK's reach clamp: these legs are straight).
        for ankle in [7, 8] {
            let drift = (after[10][ankle] - after[0][ankle]).truncate().length();
            assert!(drift < 5e-3, "ankle {ankle} drifted {drift} m");
        }
        // In the air, once the last swing has landed, nothing changes.
        for t in 40 + SWING_FRAMES + 1..60 {
            assert_eq!(planted[t], rotations[t], "frame {t}");
        }
        // Bone lengths are kept: only rotations changed.
        for t in [20, 30] {
            let shin = |p: &[Vec3; 24]| (p[7] - p[4]).length();
            assert!((shin(&after[t]) - shin(&before[t])).abs() < 1e-4);
        }
    }

    #[test]
    fn a_gliding_body_walks_one_foot_at_a_time() {
        // 1.5 m over 3 s with no leg motion in the prediction.
        let (skeleton, roots, rotations) = gliding(0.015, 100, 100);
        let before = positions(&skeleton, &roots, &rotations);
        let walked = plant_feet(&skeleton, &roots, rotations);
        let after = positions(&skeleton, &roots, &walked);
        let moving = |t: usize, ankle: usize| {
            (after[t + 1][ankle] - after[t][ankle]).truncate().length() > 0.005
        };
        for ankle in [7, 8] {
            let steps = (1..99)
                .filter(|&t| moving(t, ankle) && !moving(t - 1, ankle))
                .count();
            assert!(steps >= 3, "ankle {ankle} stepped {steps} times");
            // The feet keep up with the body.
            let behind = (after[99][0] - after[99][ankle]).truncate().length();
            assert!(behind < 0.3, "ankle {ankle} is {behind} m from the pelvis");
        }
        for t in 0..99 {
            assert!(
                !(moving(t, 7) && moving(t, 8)),
                "both feet swing at frame {t}"
            );
        }
        // A swinging foot is lifted off the floor.
        let floor = before[0][7].z;
        let highest = after.iter().map(|p| p[7].z).fold(f32::MIN, f32::max);
        assert!(highest > floor + 0.5 * SWING_LIFT, "swing peak {highest}");
        let (fs_before, fs_after) = (foot_sliding(&before), foot_sliding(&after));
        assert!(
            fs_after < 0.3 * fs_before,
            "foot sliding {fs_before} → {fs_after}"
        );
    }
}
