//! The procedural animator: per-frame goals ([`super::plan`]) + matched
//! mocap gait ([`super::gait`]) → a joints24 [`HumanMotion`].
//!
//! Order per frame: gait pose on the planned path → floor correction →
//! torso lean and squat so low grasps are reachable → two-bone arm IK to the
//! palm targets (blended by the hand weight) → foot planting with two-bone
//! leg IK. Positions always come from FK of the final global rotations, so
//! bone lengths are exact.

use glam::{Quat, Vec2, Vec3};
use motion_format::{HandContact, HumanMotion, ROTATED_JOINT_COUNT, Skeleton};

use super::DataError;
use super::gait::MotionDatabase;
use super::kin::{Pose, align_frames, heading, rotate_joints, subtree, two_bone_ik, wrap_angle};
use super::plan::FrameGoal;

/// Measurements of a body used for planning and animation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyDims {
    /// Stature relative to the default 1.70 m body.
    pub scale: f32,
    /// Hip → knee → ankle length, metres.
    pub leg: f32,
    /// Shoulder height in the rest pose, metres.
    pub shoulder_height: f32,
    /// Half the distance between the shoulders, metres.
    pub shoulder_half_width: f32,
    /// Shoulder → elbow → wrist → palm length, metres.
    pub arm: f32,
}

impl BodyDims {
    /// Measures `skeleton`.
    pub fn of(skeleton: &Skeleton) -> Self {
        let rest = skeleton.rest_positions();
        let len = |j: usize| skeleton.rest_offsets[j].length();
        Self {
            scale: rest[15].z / Skeleton::default_body().rest_positions()[15].z,
            leg: len(4) + len(7),
            shoulder_height: rest[16].z,
            shoulder_half_width: (rest[16].x - rest[17].x) / 2.0,
            arm: len(18) + len(20) + len(22),
        }
    }

    /// Rest shoulder positions in the root frame (x forward, y left, z up).
    pub fn shoulders_local(&self) -> [Vec3; 2] {
        [
            Vec3::new(0.0, self.shoulder_half_width, self.shoulder_height),
            Vec3::new(0.0, -self.shoulder_half_width, self.shoulder_height),
        ]
    }
}

/// Maximum forward lean of the torso, radians.
const MAX_LEAN: f32 = 1.4;
/// Maximum squat depth, in leg lengths.
const MAX_SQUAT: f32 = 0.45;
/// Arms reach at most this fraction of their length.
const REACH: f32 = 0.93;

const ARM: [[usize; 3]; 2] = [[16, 18, 20], [17, 19, 21]];
const LEG: [[usize; 3]; 2] = [[1, 4, 7], [2, 5, 8]];

fn apply_bend(pose: &mut Pose, yaw: f32, bend: f32, leg: f32) {
    if bend <= 0.0 {
        return;
    }
    let left = Quat::from_rotation_z(yaw) * Vec3::Y;
    let theta = bend * MAX_LEAN;
    pose.root.z -= bend * MAX_SQUAT * leg;
    // The pelvis tips forward by 30 %; the chest ends up at the full angle,
    // bent over the three spine joints.
    pose.global[0] = (Quat::from_axis_angle(left, 0.3 * theta) * pose.global[0]).normalize();
    for (j, share) in [(3, 0.4), (6, 0.3), (9, 0.3)] {
        let joints = subtree(j);
        rotate_joints(pose, &joints, Quat::from_axis_angle(left, share * theta));
    }
}

/// Smallest bend (0..1) that brings `target` within reach of shoulder `s`.
fn required_bend(
    sk: &Skeleton,
    base: &Pose,
    yaw: f32,
    leg: f32,
    dims: &BodyDims,
    s: usize,
    target: Vec3,
) -> f32 {
    for k in 0..=20 {
        let b = k as f32 / 20.0;
        let mut p = *base;
        apply_bend(&mut p, yaw, b, leg);
        let pos = sk.positions_from_global(p.root, &p.global);
        if pos[ARM[s][0]].distance(target) <= REACH * dims.arm {
            return b;
        }
    }
    1.0
}

fn max_filter(values: &[f32], half: usize) -> Vec<f32> {
    (0..values.len())
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(values.len());
            values[lo..hi].iter().cloned().fold(0.0, f32::max)
        })
        .collect()
}

fn smooth(values: &[f32], half: usize) -> Vec<f32> {
    (0..values.len())
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(values.len());
            values[lo..hi].iter().sum::<f32>() / (hi - lo) as f32
        })
        .collect()
}

/// Arm IK putting the palm joint of hand `s` on `target`, palm facing along
/// `-normal`, fingers along the surface.
fn place_hand(sk: &Skeleton, pose: &mut Pose, s: usize, target: Vec3, normal: Vec3, yaw: f32) {
    let pos = sk.positions_from_global(pose.root, &pose.global);
    let shoulder = pos[ARM[s][0]];
    let reach = (target - shoulder).normalize_or_zero();
    let along = (reach - reach.dot(normal) * normal * 0.8)
        .try_normalize()
        .unwrap_or(reach);
    let rest_dir = sk.rest_offsets[22 + s];
    // SMPL T-pose palms face down (−z).
    let hand = align_frames(rest_dir, -Vec3::Z, along, -normal)
        .unwrap_or_else(|| super::kin::swing(rest_dir, along));
    let wrist_target = target - hand * rest_dir;
    let side = if s == 0 { 1.0 } else { -1.0 };
    let body = Quat::from_rotation_z(yaw);
    let pole = shoulder + body * Vec3::new(-0.35, side * 0.45, -0.5);
    two_bone_ik(sk, pose, ARM[s], wrist_target, pole);
    pose.global[ARM[s][2]] = hand;
}

/// Animates `goals` on `skeleton`. The object is not touched; returns the
/// motion with ground-truth contact labels.
pub fn animate(
    skeleton: &Skeleton,
    goals: &[FrameGoal],
    db: &MotionDatabase,
    fps: f32,
) -> Result<HumanMotion, DataError> {
    let n = goals.len();
    if n == 0 {
        return Err(DataError::EmptyPlan);
    }
    let dims = BodyDims::of(skeleton);
    // Planned velocity in the heading frame, leg lengths per second.
    let mut vel = Vec::with_capacity(n);
    let mut turn = Vec::with_capacity(n);
    let mut speed = Vec::with_capacity(n);
    for t in 0..n {
        let (a, b) = (t.saturating_sub(1), (t + 1).min(n - 1));
        let dt = (b - a).max(1) as f32 / fps;
        let d = goals[b].root - goals[a].root;
        let local = Vec2::from_angle(-goals[t].yaw).rotate(d) / dt;
        vel.push(local / dims.leg);
        speed.push(local.length());
        turn.push(wrap_angle(goals[b].yaw - goals[a].yaw) / dt);
    }
    let gait = db.synthesize(&vel, &turn);
    if gait.len() != n {
        return Err(DataError::NoMocap);
    }
    let mut poses: Vec<Pose> = (0..n)
        .map(|t| {
            let h = heading(goals[t].yaw);
            Pose {
                root: goals[t]
                    .root
                    .extend(gait[t].height * dims.leg + 0.02 * dims.scale),
                global: gait[t].local.map(|q| (h * q).normalize()),
            }
        })
        .collect();
    // Floor: planted foot joints at their rest height (2 cm, scaled).
    let mut planted_z = Vec::new();
    for (t, p) in poses.iter().enumerate() {
        let pos = skeleton.positions_from_global(p.root, &p.global);
        for s in 0..2 {
            if gait[t].contact[s] {
                planted_z.push(pos[10 + s].z);
            }
        }
    }
    if !planted_z.is_empty() {
        planted_z.sort_by(f32::total_cmp);
        let median = planted_z[planted_z.len() / 2];
        let dz = 0.02 * dims.scale - median;
        for p in &mut poses {
            p.root.z += dz;
        }
    }
    // Torso bend so that low targets are reachable.
    // Walking people bend more at the hips than at the knees: half the
    // squat while moving.
    let squat: Vec<f32> = speed
        .iter()
        .map(|v| 1.0 - 0.5 * (v / 0.3).clamp(0.0, 1.0))
        .collect();
    // Gait foot trajectory before any bending: the legs follow it (planted
    // or swinging), so squatting never pushes a foot through the floor.
    let foot_floor = 0.02 * dims.scale;
    let gait_ankles: Vec<[Vec3; 2]> = poses
        .iter()
        .map(|p| {
            let pos = skeleton.positions_from_global(p.root, &p.global);
            [0, 1].map(|s| {
                let lift = (foot_floor - pos[10 + s].z).max(0.0);
                pos[LEG[s][2]] + Vec3::Z * lift
            })
        })
        .collect();
    let mut bend = vec![0.0_f32; n];
    for t in 0..n {
        for s in 0..2 {
            let h = goals[t].hands[s];
            if let (Some(g), true) = (h.grasp, h.weight > 0.0) {
                let target = goals[t].object.apply(g.palm_target());
                let b = required_bend(
                    skeleton,
                    &poses[t],
                    goals[t].yaw,
                    dims.leg * squat[t],
                    &dims,
                    s,
                    target,
                );
                bend[t] = bend[t].max(b * h.weight.min(1.0).sqrt());
            }
        }
    }
    // A max filter then a box filter of the same radius: smooth, and never
    // below what a frame needs.
    let bend = smooth(&max_filter(&bend, 8), 8);
    for t in 0..n {
        apply_bend(&mut poses[t], goals[t].yaw, bend[t], dims.leg * squat[t]);
    }
    // Arms.
    for t in 0..n {
        for (s, arm) in ARM.iter().enumerate() {
            let h = goals[t].hands[s];
            let Some(g) = h.grasp else { continue };
            if h.weight <= 0.0 {
                continue;
            }
            let before = poses[t];
            let target = goals[t].object.apply(g.palm_target());
            let normal = goals[t].object.rotation * g.normal;
            place_hand(skeleton, &mut poses[t], s, target, normal, goals[t].yaw);
            if h.weight < 1.0 {
                let w = h.weight;
                for &j in arm {
                    poses[t].global[j] = before.global[j].slerp(poses[t].global[j], w).normalize();
                }
            }
        }
    }
    // Feet: planted ankles stay where they landed, swinging ones follow the
    // gait; two-bone leg IK every frame.
    let standing: Vec<bool> = speed.iter().map(|&v| v < 0.08).collect();
    for s in 0..2 {
        let mut lock: Option<Vec3> = None;
        let mut release: Option<(Vec3, usize)> = None;
        for t in 0..n {
            let desired = gait_ankles[t][s];
            let planted = gait[t].contact[s] || standing[t];
            let target = if planted {
                release = None;
                *lock.get_or_insert(desired)
            } else {
                if let Some(l) = lock.take() {
                    release = Some((l, 0));
                }
                match release {
                    Some((l, k)) if k < 4 => {
                        release = Some((l, k + 1));
                        l.lerp(desired, (k + 1) as f32 / 5.0)
                    }
                    _ => desired,
                }
            };
            let pos = skeleton.positions_from_global(poses[t].root, &poses[t].global);
            let forward = Quat::from_rotation_z(goals[t].yaw) * Vec3::X;
            let pole = pos[LEG[s][1]] + forward * 0.5;
            let ankle_rot = poses[t].global[LEG[s][2]];
            two_bone_ik(skeleton, &mut poses[t], LEG[s], target, pole);
            poses[t].global[LEG[s][2]] = ankle_rot;
        }
    }
    // Toes: a foot joint below the floor (mocap toe-off, clip ends) is
    // pitched up about the ankle.
    for (t, pose) in poses.iter_mut().enumerate() {
        let left = Quat::from_rotation_z(goals[t].yaw) * Vec3::Y;
        for s in 0..2 {
            let ankle = LEG[s][2];
            let base = pose.global[ankle];
            for k in 0..=12 {
                let pos = skeleton.positions_from_global(pose.root, &pose.global);
                if pos[10 + s].z >= foot_floor - 0.005 {
                    break;
                }
                let q = Quat::from_axis_angle(left, -0.1 * (k + 1) as f32);
                pose.global[ankle] = (q * base).normalize();
                pose.global[10 + s] = pose.global[ankle];
            }
        }
    }
    let roots: Vec<Vec3> = poses.iter().map(|p| p.root).collect();
    let globals: Vec<[Quat; ROTATED_JOINT_COUNT]> = poses.iter().map(|p| p.global).collect();
    let motion = HumanMotion::from_global_rotations(fps, skeleton.clone(), roots, globals)?;
    let contacts = (0..n)
        .map(|t| {
            let on = |s: usize| {
                let h = goals[t].hands[s];
                h.attached
                    && h.grasp.is_some_and(|g| {
                        motion.joint_positions[t][22 + s]
                            .distance(goals[t].object.apply(g.palm_target()))
                            < 0.05
                    })
            };
            HandContact {
                left: on(0),
                right: on(1),
            }
        })
        .collect();
    Ok(motion.with_contacts(contacts)?)
}
