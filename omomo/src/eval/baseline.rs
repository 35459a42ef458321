//! The no-learning baseline: the procedural animator of [`crate::data`]
//! driven only by the object track. The person stands behind the object
//! relative to its motion (or facing it while it rests), walks along with it
//! by motion matching, and holds it with both hands — on the mesh vertices
//! nearest to a neutral two-handed hold — whenever it moves.

use capture_format::ObjectMesh;
use glam::{Quat, Vec2, Vec3};
use motion_format::{HumanMotion, Skeleton};

use crate::contact::{box_mean, travel_headings};
use crate::data::DataError;
use crate::data::animate::animate;
use crate::data::gait::MotionDatabase;
use crate::data::objects::Grasp;
use crate::data::plan::{FrameGoal, HandGoal, Rigid};

/// Frames within `half` of a `true` frame become `true`.
fn dilate(flags: &[bool], half: usize) -> Vec<bool> {
    (0..flags.len())
        .map(|i| {
            flags[i.saturating_sub(half)..(i + half + 1).min(flags.len())]
                .iter()
                .any(|&f| f)
        })
        .collect()
}

/// Animates a person for an object track at `fps` on `skeleton`.
pub fn baseline_motion(
    mesh: &ObjectMesh,
    poses: &[(Quat, Vec3)],
    skeleton: &Skeleton,
    db: &MotionDatabase,
    fps: f32,
) -> Result<HumanMotion, DataError> {
    let n = poses.len();
    if n == 0 || mesh.vertices.is_empty() {
        return Err(DataError::EmptyPlan);
    }
    let rest_centroid = mesh.vertices.iter().copied().sum::<Vec3>() / mesh.vertices.len() as f32;
    let radius = mesh
        .vertices
        .iter()
        .map(|v| (*v - rest_centroid).truncate().length())
        .fold(0.0_f32, f32::max)
        .min(0.6);
    let centroids: Vec<Vec3> = poses.iter().map(|(q, t)| *q * rest_centroid + *t).collect();
    let planar: Vec<Vec2> = box_mean(
        &centroids.iter().map(|c| c.truncate()).collect::<Vec<_>>(),
        7,
    );
    let moving: Vec<bool> = (0..n)
        .map(|t| {
            let (a, b) = (t.saturating_sub(1), (t + 1).min(n - 1));
            let dt = (b - a).max(1) as f32 / fps;
            let lin = centroids[b].distance(centroids[a]) / dt;
            let ang = poses[b].0.angle_between(poses[a].0) / dt;
            lin > 0.05 || ang > 0.2
        })
        .collect();
    let holding = dilate(&moving, (0.3 * fps) as usize);
    // Facing: direction of travel while the object moves horizontally, else
    // keep the previous facing; initially towards the first travel.
    let (_, dir) = travel_headings(&planar);
    let stand = radius + 0.3;
    let goals_root: Vec<(Vec2, f32)> = (0..n)
        .map(|t| {
            let d = dir[t].try_normalize().unwrap_or(Vec2::X);
            (planar[t] - d * stand, d.y.atan2(d.x))
        })
        .collect();
    // Grasps: per holding span, the vertices nearest a neutral hold.
    let mut goals: Vec<FrameGoal> = (0..n)
        .map(|t| FrameGoal {
            root: goals_root[t].0,
            yaw: goals_root[t].1,
            object: Rigid::new(poses[t].0, poses[t].1),
            hands: [HandGoal {
                weight: 0.0,
                grasp: None,
                attached: false,
            }; 2],
        })
        .collect();
    let ramp = (0.4 * fps) as usize;
    let mut t = 0;
    while t < n {
        if !holding[t] {
            t += 1;
            continue;
        }
        let start = t;
        while t < n && holding[t] {
            t += 1;
        }
        let end = t;
        let frame = Rigid::new(
            Quat::from_rotation_z(goals[start].yaw),
            goals[start].root.extend(0.0),
        );
        let obj = goals[start].object;
        let inv = obj.inverse();
        let grasps = [0.2_f32, -0.2].map(|side| {
            let neutral = frame.apply(Vec3::new(stand - 0.1, side, 1.0));
            let local = inv.apply(neutral);
            let v = mesh
                .vertices
                .iter()
                .copied()
                .min_by(|a, b| {
                    a.distance_squared(local)
                        .total_cmp(&b.distance_squared(local))
                })
                .unwrap_or(local);
            Grasp {
                point: v,
                normal: (v - rest_centroid).try_normalize().unwrap_or(Vec3::Z),
            }
        });
        let lo = start.saturating_sub(ramp);
        for (k, goal) in goals
            .iter_mut()
            .enumerate()
            .take((end + ramp).min(n))
            .skip(lo)
        {
            let w = if k < start {
                1.0 - (start - k) as f32 / (ramp + 1) as f32
            } else if k >= end {
                1.0 - (k + 1 - end) as f32 / (ramp + 1) as f32
            } else {
                1.0
            };
            for (h, g) in goal.hands.iter_mut().zip(grasps) {
                if w > h.weight {
                    *h = HandGoal {
                        weight: w,
                        grasp: Some(g),
                        attached: (start..end).contains(&k),
                    };
                }
            }
        }
    }
    animate(skeleton, &goals, db, fps)
}
