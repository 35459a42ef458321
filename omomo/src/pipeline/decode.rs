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
use crate::data::kin::{Pose, two_bone_ik};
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
    let rotations: Vec<[Quat; ROTATED_JOINT_COUNT]> = rotations
        .iter()
        .zip(&roots)
        .zip(left.iter().zip(&right))
        .map(|((global, root), (l, r))| reach_palms(&skeleton, *root, *global, [l[0], r[0]]))
        .collect();
    // Standing feet stay where they stand (see `feet`).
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
