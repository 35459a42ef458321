//! From model vectors to world-frame bodies, and from stitched windows to a
//! [`HumanMotion`].

use glam::{Quat, Vec3};
use motion_format::rotation::{SMPL_TO_INTERNAL, quat_from_rotation_6d};
use motion_format::skeleton::parent;
use motion_format::{
    HandContact, HumanMotion, JOINT_COUNT, MotionMetadata, ObjectAnimation, ROTATED_JOINT_COUNT,
    Skeleton,
};

use super::{
    Context, PipelineError, WindowResult, per_window, smooth, stitch, stitch_positions,
    stitch_rotations, wrap,
};
use crate::canon::CanonFrame;
use crate::contact::{ContactMode, ContactSolver};
use crate::data::kin::{Pose, rotate_joints, subtree, two_bone_ik};
use crate::normalize::{JOINT_POSITION_DIM, JointStats};
use crate::sampler::SamplerKind;
use crate::windows::BODY_DIM;
use capture_format::ObjectMesh;

/// The first `frames` rows of one sample's stage-2 output (`[W, 204]`,
/// row-major) as world joint positions and world global rotations in the
/// SMPL rest convention.
///
/// A 6D pair with no defined rotation (zero or parallel vectors, which a
/// clamped network output can in principle produce) decodes to the
/// identity rather than failing the request.
pub(super) fn body_frames(
    rows: &[f32],
    frames: usize,
    stats: &JointStats,
    frame: &CanonFrame,
) -> (Vec<[Vec3; JOINT_COUNT]>, Vec<[Quat; ROTATED_JOINT_COUNT]>) {
    let to_world = frame.to_world();
    let mut joints = Vec::with_capacity(frames);
    let mut rotations = Vec::with_capacity(frames);
    for row in rows.chunks_exact(BODY_DIM).take(frames) {
        let mut positions = [0f32; JOINT_POSITION_DIM];
        positions.copy_from_slice(&row[..JOINT_POSITION_DIM]);
        let canonical = stats.denormalize(&positions);
        joints.push(canonical.map(|p| to_world.point(p)));
        rotations.push(std::array::from_fn(|j| {
            let at = JOINT_POSITION_DIM + 6 * j;
            let mut d6 = [0f32; 6];
            d6.copy_from_slice(&row[at..at + 6]);
            to_world.rotation(quat_from_rotation_6d(d6).unwrap_or(Quat::IDENTITY))
        }));
    }
    (joints, rotations)
}

/// Sample `s` of every window, stitched into one motion.
pub(super) fn motion(
    ctx: &Context<'_>,
    poses: &[(Quat, Vec3)],
    mesh: &ObjectMesh,
    results: &[WindowResult],
    s: usize,
) -> Result<HumanMotion, PipelineError> {
    let plan = ctx.plan;
    let joints = stitch_positions(plan, &per_window(results, |w| w.joints[s].clone()))?;
    let smpl_rotations = stitch_rotations(plan, &per_window(results, |w| w.rotations[s].clone()))?;
    let contacts = stitch(
        plan,
        &per_window(results, |w| w.contacts[s].clone()),
        |old, new, w| {
            if w < 0.5 { *old } else { *new }
        },
    )?;
    // g_internal = g_smpl · SMPL_TO_INTERNAL⁻¹ (motion_format::rotation).
    let to_internal = SMPL_TO_INTERNAL.inverse();
    let rotations: Vec<[Quat; ROTATED_JOINT_COUNT]> = smpl_rotations
        .iter()
        .map(|frame| frame.map(|g| (g * to_internal).normalize()))
        .collect();
    let skeleton = measured_skeleton(&joints, &rotations);
    // One consistent body: joint positions are the skeleton's forward
    // kinematics of the predicted rotations from the predicted pelvis (what
    // GLB and BVH show too), with the arms then bent by two-bone IK so the
    // palms reach the contact-constrained stage-1 palms.
    let left = stitch_positions(plan, &per_window(results, |w| wrap(&w.left[s])))?;
    let right = stitch_positions(plan, &per_window(results, |w| wrap(&w.right[s])))?;
    // Jitter and spikes of the prediction removed first (see `smooth`).
    let roots = smooth::smooth_points(&joints.iter().map(|p| p[0]).collect::<Vec<_>>());
    let rotations = smooth::smooth_rotations(&rotations);
    let left = wrap(&smooth::smooth_points(
        &left.iter().map(|p| p[0]).collect::<Vec<_>>(),
    ));
    let right = wrap(&smooth::smooth_points(
        &right.iter().map(|p| p[0]).collect::<Vec<_>>(),
    ));
    let targets: Vec<[Vec3; 2]> = left.iter().zip(&right).map(|(l, r)| [l[0], r[0]]).collect();
    let reached: Vec<[Quat; ROTATED_JOINT_COUNT]> = rotations
        .iter()
        .zip(&roots)
        .zip(&targets)
        .map(|((global, root), palms)| reach_palms(&skeleton, *root, *global, *palms))
        .collect();
    // A body too far from what it holds steps closer (see `reach_shifts`),
    // twice: the arms bend differently from where the body stands after the
    // first step, so some holds are still short of the object. A body
    // standing over a hold too low for its arms bends down to it (see
    // `reach_bends`), and steps once more from there. Only changed frames
    // need their arms solved again (from the predicted pose, bent where it
    // bends, as the first time).
    let (mut roots, mut base, mut rotations) = (roots, rotations, reached);
    let step = |roots: &mut Vec<Vec3>,
                base: &[[Quat; ROTATED_JOINT_COUNT]],
                rotations: &mut Vec<[Quat; ROTATED_JOINT_COUNT]>| {
        let shifts = reach_shifts(&skeleton, roots, rotations, &targets, &contacts);
        for (t, shift) in shifts.iter().enumerate() {
            if *shift != Vec3::ZERO {
                roots[t] += *shift;
                rotations[t] = reach_palms(&skeleton, roots[t], base[t], targets[t]);
            }
        }
    };
    for _ in 0..REACH_PASSES {
        step(&mut roots, &base, &mut rotations);
    }
    let bends = reach_bends(&skeleton, &roots, &base, &rotations, &targets, &contacts);
    for (t, bend) in bends.iter().enumerate() {
        if let Some((axis, angle)) = bend {
            bend_upper_body(&mut base[t], roots[t], *axis, *angle);
            rotations[t] = reach_palms(&skeleton, roots[t], base[t], targets[t]);
        }
    }
    if bends.iter().any(Option::is_some) {
        step(&mut roots, &base, &mut rotations);
    }
    // A free hand the arm could not lift clear of the object draws back.
    let rotations = match ctx.options.contact_mode {
        ContactMode::Hysteresis(config) if config.clearance > 0.0 => retract_free_palms(
            ctx.solver,
            &skeleton,
            &roots,
            rotations,
            poses,
            &contacts,
            config.clearance,
        ),
        _ => rotations,
    };
    // Standing feet stay where they stand and step when the body moves on
    // (see `feet`).
    let rotations = super::feet::plant_feet(&skeleton, &roots, rotations);
    let object = ObjectAnimation {
        name: String::from("object"),
        rotations: poses.iter().map(|p| p.0).collect(),
        translations: poses.iter().map(|p| p.1).collect(),
        vertices: mesh.vertices.clone(),
        faces: mesh.faces.clone(),
    };
    let metadata = MotionMetadata {
        model_id: ctx.bundle.id.clone(),
        sample_index: u32::try_from(s).unwrap_or(u32::MAX),
        options: options_json(ctx),
    };
    Ok(HumanMotion::from_global_rotations(
        capture_format::SYNTHESIS_FPS as f32,
        skeleton,
        roots,
        rotations,
    )?
    .with_contacts(contacts.into_iter().collect::<Vec<HandContact>>())?
    .with_object(object)?
    .with_metadata(metadata))
}

/// Shoulder → elbow → wrist of the left and right arm; the palm is the
/// wrist's child (22, 23).
const ARMS: [[usize; 3]; 2] = [[16, 18, 20], [17, 19, 21]];
const PALMS: [usize; 2] = [22, 23];

/// `global` with each arm bent so its palm reaches `palms` (world), the
/// hand keeping its orientation and the elbow bending towards where it was.
fn reach_palms(
    skeleton: &Skeleton,
    root: Vec3,
    global: [Quat; ROTATED_JOINT_COUNT],
    palms: [Vec3; 2],
) -> [Quat; ROTATED_JOINT_COUNT] {
    let mut pose = Pose { root, global };
    for (arm, (&palm, target)) in ARMS.iter().zip(PALMS.iter().zip(palms)) {
        if !target.is_finite() {
            continue;
        }
        let positions = skeleton.positions_from_global(pose.root, &pose.global);
        let wrist_target = target - (positions[palm] - positions[arm[2]]);
        let pole = positions[arm[1]];
        two_bone_ik(skeleton, &mut pose, *arm, wrist_target, pole);
    }
    pose.global
}

/// Frames over which a reach shift is averaged (Gaussian σ), so the body
/// steps towards the object instead of jumping.
const REACH_SIGMA: f32 = 6.0;
/// Frames next to a frame that needs a shift or a bend over which it is
/// held before smoothing (2σ): the body moves in before the grip.
const REACH_HOLD_OVER: usize = 12;
/// Rounds of [`reach_shifts`].
const REACH_PASSES: usize = 2;

/// `t` and then the frames of `0..n` ever farther from it, up to `radius`
/// on each side.
fn nearest_first(t: usize, radius: usize, n: usize) -> impl Iterator<Item = usize> {
    (0..=radius)
        .flat_map(move |d| [t.checked_sub(d), Some(t + d).filter(|_| d > 0)])
        .flatten()
        .filter(move |&s| s < n)
}
/// A held palm missing its target by less than this needs no shift, metres.
const REACH_TOLERANCE: f32 = 0.01;

/// Per frame, the horizontal pelvis shift that lets the arms reach the
/// palms that hold the object: where a held palm's IK falls short of its
/// target (the predicted body stands too far away), the mean shortfall of
/// the held palms that miss, smoothed over time so the body moves in and out
/// gradually. Zero everywhere when every held palm is reached.
fn reach_shifts(
    skeleton: &Skeleton,
    roots: &[Vec3],
    rotations: &[[Quat; ROTATED_JOINT_COUNT]],
    targets: &[[Vec3; 2]],
    contacts: &[HandContact],
) -> Vec<Vec3> {
    let n = roots
        .len()
        .min(rotations.len())
        .min(targets.len())
        .min(contacts.len());
    let raw: Vec<Vec3> = (0..n)
        .map(|t| {
            let held = [contacts[t].left, contacts[t].right];
            if !held.iter().any(|h| *h) {
                return Vec3::ZERO;
            }
            let positions = skeleton.positions_from_global(roots[t], &rotations[t]);
            // Over the palms that miss: one that reaches keeps reaching
            // after the step, its arm bending to it.
            let (mut sum, mut count) = (Vec3::ZERO, 0);
            for h in 0..2 {
                if held[h] && targets[t][h].is_finite() {
                    let miss = targets[t][h] - positions[PALMS[h]];
                    if miss.length() > REACH_TOLERANCE {
                        sum += miss;
                        count += 1;
                    }
                }
            }
            if count == 0 {
                Vec3::ZERO
            } else {
                (sum / count as f32).with_z(0.0)
            }
        })
        .collect();
    if raw.iter().all(|r| *r == Vec3::ZERO) {
        return vec![Vec3::ZERO; roots.len()];
    }
    // Each shortfall is held over the frames next to it before smoothing,
    // so the smoothed shift reaches its full value where the palm holds
    // (the body steps in before the grip) instead of half of it at a
    // span's ends, where the palm would then fall short of the object.
    let held_over: Vec<Vec3> = (0..n)
        .map(|t| {
            nearest_first(t, REACH_HOLD_OVER, n)
                .map(|s| raw[s])
                .find(|r| *r != Vec3::ZERO)
                .unwrap_or(Vec3::ZERO)
        })
        .collect();
    let mut out = smooth::gaussian(&held_over, REACH_SIGMA);
    out.resize(roots.len(), Vec3::ZERO);
    out
}

/// Largest forward bend of the upper body towards a hold, radians.
const MAX_BEND: f32 = 1.2;
/// Bends tried between none and [`MAX_BEND`].
const BEND_STEPS: usize = 24;

/// The rotation axis of a bend towards `targets` (the held ones): the
/// horizontal axis to the body's left as it faces them from `root`.
fn bend_axis(root: Vec3, targets: &[Vec3; 2], held: &HandContact) -> Option<Vec3> {
    let (mut sum, mut count) = (Vec3::ZERO, 0.0);
    for (target, on) in targets.iter().zip([held.left, held.right]) {
        if on && target.is_finite() {
            sum += *target;
            count += 1.0;
        }
    }
    if count == 0.0 {
        return None;
    }
    let towards = ((sum / count) - root).with_z(0.0).try_normalize()?;
    Some(Vec3::Z.cross(towards))
}

/// `pose` (global rotations from `root`) with the spine bent by `angle`
/// about `axis` (forward, towards what it holds, for a [`bend_axis`]), over
/// the three spine joints (40, 30, 30 %) as the procedural animator bends.
fn bend_upper_body(pose: &mut [Quat; ROTATED_JOINT_COUNT], root: Vec3, axis: Vec3, angle: f32) {
    let mut p = Pose {
        root,
        global: *pose,
    };
    for (j, share) in [(3, 0.4), (6, 0.3), (9, 0.3)] {
        rotate_joints(
            &mut p,
            &subtree(j),
            Quat::from_axis_angle(axis, share * angle),
        );
    }
    *pose = p.global;
}

/// Per frame, the forward bend (its axis and angle, radians) that brings the held palms the
/// arms still miss within reach of their shoulders (the object is held
/// lower than the predicted body can reach standing up): the smallest bend
/// of [`BEND_STEPS`] up to [`MAX_BEND`] that reaches them, or the one that
/// leaves the least shortfall; held over the frames next to it and smoothed
/// like the reach shifts, so the body bends down before the grip and
/// straightens after the release (about the axis of the nearest held
/// frame). `None` where every held palm is reached.
fn reach_bends(
    skeleton: &Skeleton,
    roots: &[Vec3],
    base: &[[Quat; ROTATED_JOINT_COUNT]],
    rotations: &[[Quat; ROTATED_JOINT_COUNT]],
    targets: &[[Vec3; 2]],
    contacts: &[HandContact],
) -> Vec<Option<(Vec3, f32)>> {
    let n = roots
        .len()
        .min(base.len())
        .min(rotations.len())
        .min(targets.len())
        .min(contacts.len());
    let arm = |h: usize| {
        (skeleton.rest_offsets[ARMS[h][1]].length() + skeleton.rest_offsets[ARMS[h][2]].length())
            * 0.999
    };
    let axes: Vec<Option<Vec3>> = (0..n)
        .map(|t| bend_axis(roots[t], &targets[t], &contacts[t]))
        .collect();
    let raw: Vec<f32> = (0..n)
        .map(|t| {
            let Some(axis) = axes[t] else {
                return 0.0;
            };
            let positions = skeleton.positions_from_global(roots[t], &rotations[t]);
            let held = [contacts[t].left, contacts[t].right];
            let missing: Vec<usize> = (0..2)
                .filter(|&h| {
                    held[h]
                        && targets[t][h].is_finite()
                        && targets[t][h].distance(positions[PALMS[h]]) > REACH_TOLERANCE
                })
                .collect();
            if missing.is_empty() {
                return 0.0;
            }
            // How far each missing wrist target lies beyond its arm's reach
            // with the spine bent by `angle`.
            let shortfall = |angle: f32| {
                let mut pose = base[t];
                bend_upper_body(&mut pose, roots[t], axis, angle);
                let bent = skeleton.positions_from_global(roots[t], &pose);
                missing
                    .iter()
                    .map(|&h| {
                        let hand = positions[PALMS[h]] - positions[ARMS[h][2]];
                        (targets[t][h] - hand).distance(bent[ARMS[h][0]]) - arm(h)
                    })
                    .fold(f32::NEG_INFINITY, f32::max)
            };
            let standing = shortfall(0.0);
            let mut best = (standing, 0.0);
            for k in 1..=BEND_STEPS {
                let angle = MAX_BEND * k as f32 / BEND_STEPS as f32;
                let s = shortfall(angle);
                if s < best.0 - 1e-3 {
                    best = (s, angle);
                }
                if s <= 0.0 {
                    break;
                }
            }
            best.1
        })
        .collect();
    if raw.iter().all(|b| *b == 0.0) {
        return vec![None; roots.len()];
    }
    // The deepest bend nearby, so the body stays bent over a hold whose
    // frames need different depths.
    let held_over: Vec<f32> = (0..n)
        .map(|t| {
            nearest_first(t, REACH_HOLD_OVER, n)
                .map(|s| raw[s])
                .fold(0.0, f32::max)
        })
        .collect();
    let smoothed = smooth::gaussian(&held_over, REACH_SIGMA);
    let mut out: Vec<Option<(Vec3, f32)>> = (0..n)
        .map(|t| {
            let angle = smoothed[t];
            if angle <= 1e-3 {
                return None;
            }
            // Outside a hold, the axis of the nearest held frame.
            let axis = nearest_first(t, 3 * REACH_HOLD_OVER, n).find_map(|s| axes[s])?;
            Some((axis, angle))
        })
        .collect();
    out.resize(roots.len(), None);
    out
}

/// `rotations` with each palm that holds nothing but still ends within
/// `clearance` of the object (its arm could not reach the cleared target
/// [`ContactSolver::solve`] gave it) drawn back towards its shoulder until it
/// is clear; the offsets are smoothed over time before the arm is bent.
fn retract_free_palms(
    solver: &ContactSolver,
    skeleton: &Skeleton,
    roots: &[Vec3],
    rotations: Vec<[Quat; ROTATED_JOINT_COUNT]>,
    poses: &[(Quat, Vec3)],
    contacts: &[HandContact],
    clearance: f32,
) -> Vec<[Quat; ROTATED_JOINT_COUNT]> {
    let n = rotations
        .len()
        .min(roots.len())
        .min(poses.len())
        .min(contacts.len());
    let positions: Vec<_> = (0..n)
        .map(|t| skeleton.positions_from_global(roots[t], &rotations[t]))
        .collect();
    let offsets: [Vec<Vec3>; 2] = std::array::from_fn(|h| {
        let raw: Vec<Vec3> = (0..n)
            .map(|t| {
                let held = if h == 0 {
                    contacts[t].left
                } else {
                    contacts[t].right
                };
                if held {
                    return Vec3::ZERO;
                }
                let palm = positions[t][PALMS[h]];
                solver
                    .retract(poses[t], palm, positions[t][ARMS[h][0]], clearance)
                    .map_or(Vec3::ZERO, |q| q - palm)
            })
            .collect();
        if raw.iter().all(|o| *o == Vec3::ZERO) {
            raw
        } else {
            smooth::smooth_points(&raw)
        }
    });
    let mut out = rotations;
    for t in 0..n {
        let offset = [offsets[0][t], offsets[1][t]];
        if offset.iter().all(|o| o.length() < 1e-4) {
            continue;
        }
        let targets: [Vec3; 2] = std::array::from_fn(|h| {
            if offset[h].length() < 1e-4 {
                Vec3::NAN
            } else {
                positions[t][PALMS[h]] + offset[h]
            }
        });
        out[t] = reach_palms(skeleton, roots[t], out[t], targets);
    }
    out
}

/// The request echoed into the motion's metadata.
fn options_json(ctx: &Context<'_>) -> serde_json::Value {
    let o = ctx.options;
    let (sampler, steps) = match o.sampler {
        SamplerKind::Ddpm => ("ddpm", ctx.bundle.schedule.steps()),
        SamplerKind::Ddim { steps } => ("ddim", steps),
    };
    serde_json::json!({
        "sampler": sampler,
        "steps": steps,
        "ddim_eta": ctx.bundle.sampler.ddim_eta,
        "samples": o.samples,
        "seed": o.seed,
        "contact_mode": format!("{:?}", o.contact_mode),
        "segment": o.segment,
        "stage1_candidates": o.stage1_candidates,
        "stage1_pick": o.stage1_pick.name(),
        "window_frames": ctx.plan.window_len,
        "overlap_frames": ctx.plan.overlap,
        "windows": ctx.plan.windows.len(),
    })
}

/// Rest offsets measured from the predicted motion: each bone vector seen in
/// its parent's rest frame, `g_parent⁻¹ (p_j − p_parent)`, averaged over the
/// frames; the root's rest height puts the lowest joint of the rest pose at
/// the default body's height above the floor.
fn measured_skeleton(
    joints: &[[Vec3; JOINT_COUNT]],
    rotations: &[[Quat; ROTATED_JOINT_COUNT]],
) -> Skeleton {
    let default = Skeleton::default_body();
    if joints.is_empty() {
        return default;
    }
    let mut offsets = [Vec3::ZERO; JOINT_COUNT];
    for j in 1..JOINT_COUNT {
        let Some(p) = parent(j) else { continue };
        let sum: Vec3 = joints
            .iter()
            .zip(rotations)
            .map(|(pos, rot)| rot[p].inverse() * (pos[j] - pos[p]))
            .sum();
        offsets[j] = sum / joints.len() as f32;
    }
    let lowest = |skeleton: &Skeleton| {
        skeleton
            .rest_positions()
            .iter()
            .map(|p| p.z)
            .fold(f32::INFINITY, f32::min)
    };
    let mut measured = Skeleton {
        rest_offsets: offsets,
    };
    let floor_clearance = lowest(&default);
    let unrooted = lowest(&measured);
    measured.rest_offsets[0] = Vec3::new(0.0, 0.0, floor_clearance - unrooted);
    if measured.rest_offsets.iter().all(|o| o.is_finite()) {
        measured
    } else {
        default
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default body standing at the origin (its pelvis at rest height)
    /// for `n` frames, the right palm alone holding during `held`.
    fn standing_with_a_right_hold(
        n: usize,
        held: std::ops::Range<usize>,
    ) -> (Skeleton, Vec3, Vec<HandContact>) {
        let skeleton = Skeleton::default_body();
        let root = Vec3::new(0.0, 0.0, skeleton.rest_positions()[0].z);
        let contacts = (0..n)
            .map(|t| HandContact {
                left: false,
                right: held.contains(&t),
            })
            .collect();
        (skeleton, root, contacts)
    }

    /// A person standing at the origin whose right palm holds a point 1.2 m
    /// ahead (out of arm's reach) during frames 40..60 of 100.
    #[test]
    fn a_body_too_far_from_a_held_palm_steps_closer() {
        let n = 100;
        let (skeleton, root, contacts) = standing_with_a_right_hold(n, 40..60);
        let rest = skeleton.rest_positions();
        let roots = vec![root; n];
        let global = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
        let target = Vec3::new(1.2, -0.2, rest[PALMS[1]].z);
        let targets: Vec<[Vec3; 2]> = (0..n).map(|_| [Vec3::NAN, target]).collect();
        let reached: Vec<_> = (0..n)
            .map(|t| reach_palms(&skeleton, roots[t], global, targets[t]))
            .collect();
        let palm = |root: Vec3, g: &[Quat; ROTATED_JOINT_COUNT]| {
            skeleton.positions_from_global(root, g)[PALMS[1]]
        };
        let before = palm(roots[50], &reached[50]).distance(target);
        assert!(before > 0.3, "the target starts out of reach ({before} m)");
        let shifts = reach_shifts(&skeleton, &roots, &reached, &targets, &contacts);
        assert_eq!(shifts.len(), n);
        // Horizontal, towards the target, gradual, and gone far from the hold.
        assert!(shifts.iter().all(|s| s.z == 0.0));
        assert!(shifts[50].x > 0.3, "{:?}", shifts[50]);
        assert!(shifts[0].length() < 1e-3 && shifts[99].length() < 1e-3);
        for t in 1..n {
            assert!(shifts[t].distance(shifts[t - 1]) < 0.1, "frame {t}");
        }
        // With the shift the arm reaches (or nearly).
        let shifted = root + shifts[50];
        let after = palm(
            shifted,
            &reach_palms(&skeleton, shifted, global, targets[50]),
        );
        assert!(
            after.distance(target) < 0.5 * before,
            "{before} → {}",
            after.distance(target)
        );
        // The body has stepped in by the time the hold starts and steps
        // back only after it ends.
        for t in [40, 59] {
            assert!(
                shifts[t].x > 0.9 * shifts[50].x,
                "frame {t}: {:?}",
                shifts[t]
            );
        }
        // Nothing held: no shift.
        let free = vec![HandContact::default(); n];
        let none = reach_shifts(&skeleton, &roots, &reached, &targets, &free);
        assert!(none.iter().all(|s| *s == Vec3::ZERO));
    }

    /// A person standing close in front of a point at hip height, below
    /// its standing reach, that its right palm holds during frames 40..60
    /// of 100.
    #[test]
    fn a_body_over_a_hold_too_low_for_its_arms_bends_down_to_it() {
        let n = 100;
        let (skeleton, root, contacts) = standing_with_a_right_hold(n, 40..60);
        let rest = skeleton.rest_positions();
        let roots = vec![root; n];
        let base = vec![[Quat::IDENTITY; ROTATED_JOINT_COUNT]; n];
        // The rest body faces -y; its right hand is on the -x side.
        let target = Vec3::new(-0.2, -0.35, 0.9 * rest[0].z);
        let targets: Vec<[Vec3; 2]> = (0..n).map(|_| [Vec3::NAN, target]).collect();
        let reached: Vec<_> = (0..n)
            .map(|t| reach_palms(&skeleton, roots[t], base[t], targets[t]))
            .collect();
        let miss = |g: &[Quat; ROTATED_JOINT_COUNT]| {
            skeleton.positions_from_global(root, g)[PALMS[1]].distance(target)
        };
        let before = miss(&reached[50]);
        assert!(before > 0.1, "the target starts out of reach ({before} m)");
        let bends = reach_bends(&skeleton, &roots, &base, &reached, &targets, &contacts);
        assert_eq!(bends.len(), n);
        // Forward, about the horizontal axis to the body's left as it
        // faces the target, within the limit, and gone far from the hold.
        let (axis, angle) = bends[50].expect("a bend while holding");
        assert!(axis.z.abs() < 1e-6 && axis.dot(target.with_z(0.0)).abs() < 1e-4);
        assert!(axis.cross(Vec3::Z).dot(target) > 0.0, "{axis}");
        assert!(angle > 0.1 && angle < MAX_BEND, "{angle}");
        assert!(bends[0].is_none() && bends[99].is_none());
        // Gradual: the body bends down before the grip and straightens
        // after the release.
        let angle_at = |t: usize| bends[t].map_or(0.0, |b| b.1);
        for t in 1..n {
            assert!((angle_at(t) - angle_at(t - 1)).abs() < 0.15, "frame {t}");
        }
        assert!(angle_at(40) > 0.9 * angle && angle_at(59) > 0.9 * angle);
        // Bent, the arm reaches the hold.
        let mut bent = base[50];
        bend_upper_body(&mut bent, root, axis, angle);
        let after = miss(&reach_palms(&skeleton, root, bent, targets[50]));
        assert!(after < 0.02, "{before} → {after} at {angle}");
        // Every held palm reached: no bend.
        let near: Vec<[Vec3; 2]> = (0..n)
            .map(|t| {
                [
                    Vec3::NAN,
                    skeleton.positions_from_global(root, &reached[t])[PALMS[1]],
                ]
            })
            .collect();
        let none = reach_bends(&skeleton, &roots, &base, &reached, &near, &contacts);
        assert!(none.iter().all(Option::is_none));
    }
}
