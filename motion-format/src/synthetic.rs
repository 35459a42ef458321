//! Synthetic, procedurally animated motions for examples, benchmarks and
//! tests: a walking-like cycle driven by sinusoids on the hips, knees, ankles,
//! spine and arms while the root walks a circle, and a box carried between
//! the palms.
//!
//! This is not a motion model: it only produces plausible, fully known data
//! (built by FK from known local rotations) so that exporters can be checked
//! against it.

use std::f32::consts::TAU;

use glam::{Quat, Vec3};

use crate::error::MotionError;
use crate::motion::{HandContact, HumanMotion, MotionMetadata, ObjectAnimation};
use crate::skeleton::{ROTATED_JOINT_COUNT, Skeleton};

/// Steps per second of the cycle (one step = half a stride).
const STEP_HZ: f32 = 1.8;
/// Walking speed, m/s.
const SPEED_M_S: f32 = 0.75;
/// Turning rate, rad/s (a circle of radius 3 m).
const TURN_RAD_S: f32 = 0.25;

/// The local rotations of the walk cycle at time `t_s` (seconds) and the
/// root position, on `skeleton`.
fn walk_pose(t_s: f32, skeleton: &Skeleton) -> (Vec3, [Quat; ROTATED_JOINT_COUNT]) {
    let phase = TAU * 0.5 * STEP_HZ * t_s;
    let (s, c) = phase.sin_cos();
    let yaw = TURN_RAD_S * t_s;
    let radius = SPEED_M_S / TURN_RAD_S;
    let pelvis_rest_z = skeleton.rest_offsets[0].z;
    let root = Vec3::new(
        radius * (1.0 - yaw.cos()),
        -radius * yaw.sin(),
        pelvis_rest_z - 0.02 + 0.015 * (2.0 * phase).cos(),
    );

    let mut q = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
    q[0] =
        Quat::from_rotation_z(yaw) * Quat::from_rotation_z(0.08 * s) * Quat::from_rotation_x(-0.05);
    // Hips: negative angles about x swing a leg forward (−y).
    q[1] = Quat::from_rotation_x(-0.45 * s) * Quat::from_rotation_y(0.03);
    q[2] = Quat::from_rotation_x(0.45 * s) * Quat::from_rotation_y(-0.03);
    let knee = |p: f32| 0.08 + 0.6 * (0.5 + 0.5 * (p + 1.4).sin()).powi(2);
    q[4] = Quat::from_rotation_x(knee(phase));
    q[5] = Quat::from_rotation_x(knee(phase + std::f32::consts::PI));
    q[7] = Quat::from_rotation_x(0.15 * s);
    q[8] = Quat::from_rotation_x(-0.15 * s);
    q[3] = Quat::from_rotation_z(-0.03 * s) * Quat::from_rotation_x(0.04);
    q[6] = Quat::from_rotation_z(-0.03 * s);
    q[9] = Quat::from_rotation_z(-0.04 * s);
    q[12] = Quat::from_rotation_x(0.05 * c);
    q[15] =
        Quat::from_rotation_x(-0.08 + 0.04 * c) * Quat::from_rotation_z(0.1 * (0.3 * t_s).sin());
    q[13] = Quat::from_rotation_y(0.1);
    q[14] = Quat::from_rotation_y(-0.1);
    // Shoulders: lower the arms from the T-pose, then swing them against the legs.
    q[16] = Quat::from_rotation_x(0.35 * s) * Quat::from_rotation_y(1.2);
    q[17] = Quat::from_rotation_x(-0.35 * s) * Quat::from_rotation_y(-1.2);
    q[18] = Quat::from_rotation_z(-(0.45 + 0.2 * s));
    q[19] = Quat::from_rotation_z(0.45 - 0.2 * s);
    q[20] = Quat::from_rotation_x(0.2 * c);
    q[21] = Quat::from_rotation_x(-0.2 * c);
    (root, q)
}

/// A walking motion of `frame_count` frames at `fps` on `skeleton`, with
/// alternating contact labels and metadata naming this generator.
pub fn walk(frame_count: usize, fps: f32, skeleton: Skeleton) -> Result<HumanMotion, MotionError> {
    let mut roots = Vec::with_capacity(frame_count);
    let mut locals = Vec::with_capacity(frame_count);
    for i in 0..frame_count {
        let (root, local) = walk_pose(i as f32 / fps, &skeleton);
        roots.push(root);
        locals.push(local);
    }
    let contacts = (0..frame_count)
        .map(|i| {
            let t = i as f32 / fps;
            HandContact {
                left: (0.7 * t).sin() > -0.2,
                right: (0.7 * t + 1.0).sin() > -0.2,
            }
        })
        .collect();
    let metadata = MotionMetadata {
        model_id: "synthetic-walk".to_owned(),
        sample_index: 0,
        options: serde_json::json!({ "generator": "motion_format::synthetic::walk" }),
    };
    Ok(HumanMotion::from_local(fps, skeleton, roots, locals)?
        .with_contacts(contacts)?
        .with_metadata(metadata))
}

/// [`walk`] with a box of `box_subdivisions` quads per face edge carried
/// between the palms (its pose follows the palms and the pelvis heading).
pub fn walk_with_box(
    frame_count: usize,
    fps: f32,
    skeleton: Skeleton,
    box_subdivisions: u32,
) -> Result<HumanMotion, MotionError> {
    let motion = walk(frame_count, fps, skeleton)?;
    let (vertices, faces) = box_mesh(Vec3::new(0.4, 0.3, 0.3), box_subdivisions);
    let mut rotations = Vec::with_capacity(frame_count);
    let mut translations = Vec::with_capacity(frame_count);
    for (pos, global) in motion.joint_positions.iter().zip(&motion.global_rotations) {
        let between_palms = 0.5 * (pos[22] + pos[23]);
        let heading = global[0];
        rotations.push(heading);
        translations.push(between_palms + heading * Vec3::new(0.0, -0.25, 0.0));
    }
    let object = ObjectAnimation {
        name: "box".to_owned(),
        rotations,
        translations,
        vertices,
        faces,
    };
    motion.with_object(object)
}

/// A closed box centred on the origin with `size` edge lengths, each face a
/// grid of `subdivisions × subdivisions` quads (at least 1), outward-facing
/// counter-clockwise triangles. Vertices are not shared between faces.
pub fn box_mesh(size: Vec3, subdivisions: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let n = subdivisions.max(1);
    let half = 0.5 * size;
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    // (normal, u axis, v axis) with u × v = normal, so the winding faces out.
    let sides = [
        (Vec3::X, Vec3::Y, Vec3::Z),
        (Vec3::NEG_X, Vec3::Z, Vec3::Y),
        (Vec3::Y, Vec3::Z, Vec3::X),
        (Vec3::NEG_Y, Vec3::X, Vec3::Z),
        (Vec3::Z, Vec3::X, Vec3::Y),
        (Vec3::NEG_Z, Vec3::Y, Vec3::X),
    ];
    for (normal, u, v) in sides {
        let base = vertices.len() as u32;
        for i in 0..=n {
            for k in 0..=n {
                let a = 2.0 * i as f32 / n as f32 - 1.0;
                let b = 2.0 * k as f32 / n as f32 - 1.0;
                vertices.push((normal + a * u + b * v) * half);
            }
        }
        for i in 0..n {
            for k in 0..n {
                let v00 = base + i * (n + 1) + k;
                let v10 = v00 + n + 1;
                faces.push([v00, v10, v10 + 1]);
                faces.push([v00, v10 + 1, v00 + 1]);
            }
        }
    }
    (vertices, faces)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_faces_point_outwards() {
        let (v, f) = box_mesh(Vec3::ONE, 2);
        assert_eq!(v.len(), 6 * 9);
        assert_eq!(f.len(), 6 * 8);
        for tri in f {
            let [a, b, c] = tri.map(|i| v[i as usize]);
            let n = (b - a).cross(c - a);
            let centre = (a + b + c) / 3.0;
            assert!(n.dot(centre) > 0.0, "inward triangle {tri:?}");
        }
    }

    #[test]
    fn walk_moves_forward_and_keeps_feet_near_the_floor() {
        let m = walk_with_box(90, 30.0, Skeleton::default_body(), 1).unwrap();
        assert_eq!(m.frame_count(), 90);
        let travelled = (m.root_translation[89] - m.root_translation[0]).length();
        assert!((1.8..2.4).contains(&travelled), "{travelled}");
        let min_foot = m
            .joint_positions
            .iter()
            .map(|p| p[10].z.min(p[11].z))
            .fold(f32::MAX, f32::min);
        assert!((-0.05..0.08).contains(&min_foot), "{min_foot}");
    }
}
