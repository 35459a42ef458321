//! The skinned body we draw in GLB files and measure MPVPE on: one smooth,
//! closed, tapered capsule (elliptic cross-section) per body segment around
//! the skeleton's rest pose, generated from the motion's own skeleton, so no
//! licensed body model is involved. Every skeleton that is not degenerate
//! gets the same number of vertices and the same triangles (the rings of
//! each capsule are counted on the default body), so two bodies' vertices
//! correspond one to one; the skinning weights follow each body's own
//! proportions.
//!
//! Skinning: each capsule belongs to the joint that rotates it (the thigh to
//! the hip, the forearm to the elbow). Within a blend zone around each end
//! that sits on a joint, weight moves smoothly to the neighbouring joint:
//! exactly 50/50 on the joint plane, so both capsules meeting at an elbow,
//! knee or shoulder follow the same transform there and the joint bends
//! without tearing. At most three influences, normalized to sum to 1.

use glam::{Quat, Vec3};

use crate::skeleton::{JOINT_COUNT, PARENTS, ROTATED_JOINT_COUNT, Skeleton};

/// Vertices around each ring.
const RING_SEGMENTS: usize = 16;
/// Rings in each hemispherical cap, pole excluded.
const CAP_RINGS: usize = 4;

/// One capsule, in the default body's metres (scaled by the body's size).
struct Segment {
    /// The joint that carries it.
    owner: usize,
    /// Start and end points: a joint index plus an offset in metres
    /// (internal rest frame).
    start: (usize, Vec3),
    end: (usize, Vec3),
    /// Radius at the start and at the end.
    radius: (f32, f32),
    /// Scale of the radius along the two cross-section axes (width, depth).
    shape: (f32, f32),
    /// Joint to blend with near the start (the owner's parent) and near the
    /// end (the joint the end sits on).
    blend_start: Option<usize>,
    blend_end: Option<usize>,
}

const fn at(joint: usize) -> (usize, Vec3) {
    (joint, Vec3::ZERO)
}

const fn seg(
    owner: usize,
    start: (usize, Vec3),
    end: (usize, Vec3),
    radius: (f32, f32),
    shape: (f32, f32),
    blend_start: Option<usize>,
    blend_end: Option<usize>,
) -> Segment {
    Segment {
        owner,
        start,
        end,
        radius,
        shape,
        blend_start,
        blend_end,
    }
}

/// The body plan. Widths are along the body's left–right axis for the torso
/// and legs, and front–back for the arms (whose thickness is vertical in the
/// T-pose, so the hands come out flat).
const SEGMENTS: [Segment; 22] = [
    // Pelvis block, spine and chest: wide and shallow.
    seg(
        0,
        (0, Vec3::new(0.0, 0.0, -0.06)),
        at(3),
        (0.15, 0.14),
        (1.0, 0.72),
        None,
        Some(3),
    ),
    seg(3, at(3), at(6), (0.14, 0.145), (1.0, 0.7), Some(0), Some(6)),
    seg(
        6,
        at(6),
        at(9),
        (0.145, 0.16),
        (1.0, 0.68),
        Some(3),
        Some(9),
    ),
    seg(
        9,
        at(9),
        (12, Vec3::new(0.0, 0.0, -0.03)),
        (0.16, 0.13),
        (1.0, 0.68),
        Some(6),
        None,
    ),
    seg(
        12,
        (12, Vec3::new(0.0, 0.0, -0.03)),
        at(15),
        (0.055, 0.05),
        (1.0, 1.0),
        Some(9),
        Some(15),
    ),
    // Head: a rounded capsule from chin to crown (0.145 above the head joint).
    seg(
        15,
        (15, Vec3::new(0.0, -0.015, 0.02)),
        (15, Vec3::new(0.0, -0.015, 0.06)),
        (0.085, 0.085),
        (0.9, 1.0),
        None,
        None,
    ),
    // Collars and arms.
    seg(
        13,
        at(13),
        at(16),
        (0.05, 0.05),
        (1.0, 1.0),
        Some(9),
        Some(16),
    ),
    seg(
        14,
        at(14),
        at(17),
        (0.05, 0.05),
        (1.0, 1.0),
        Some(9),
        Some(17),
    ),
    seg(
        16,
        at(16),
        at(18),
        (0.046, 0.038),
        (1.0, 1.0),
        Some(13),
        Some(18),
    ),
    seg(
        17,
        at(17),
        at(19),
        (0.046, 0.038),
        (1.0, 1.0),
        Some(14),
        Some(19),
    ),
    seg(
        18,
        at(18),
        at(20),
        (0.037, 0.027),
        (1.0, 0.9),
        Some(16),
        Some(20),
    ),
    seg(
        19,
        at(19),
        at(21),
        (0.037, 0.027),
        (1.0, 0.9),
        Some(17),
        Some(21),
    ),
    seg(
        20,
        at(20),
        (22, Vec3::new(0.06, 0.0, 0.0)),
        (0.03, 0.025),
        (1.3, 0.5),
        Some(18),
        None,
    ),
    seg(
        21,
        at(21),
        (23, Vec3::new(-0.06, 0.0, 0.0)),
        (0.03, 0.025),
        (1.3, 0.5),
        Some(19),
        None,
    ),
    // Legs and feet.
    seg(1, at(1), at(4), (0.075, 0.05), (1.0, 1.0), Some(0), Some(4)),
    seg(2, at(2), at(5), (0.075, 0.05), (1.0, 1.0), Some(0), Some(5)),
    seg(4, at(4), at(7), (0.05, 0.036), (1.0, 1.0), Some(1), Some(7)),
    seg(5, at(5), at(8), (0.05, 0.036), (1.0, 1.0), Some(2), Some(8)),
    seg(
        7,
        at(7),
        (10, Vec3::new(0.0, 0.0, 0.005)),
        (0.036, 0.03),
        (1.0, 0.8),
        Some(4),
        None,
    ),
    seg(
        8,
        at(8),
        (11, Vec3::new(0.0, 0.0, 0.005)),
        (0.036, 0.03),
        (1.0, 0.8),
        Some(5),
        None,
    ),
    // Toe caps, carried by the foot joints.
    seg(
        10,
        (10, Vec3::new(0.0, 0.0, 0.005)),
        (10, Vec3::new(0.0, -0.045, 0.0)),
        (0.03, 0.022),
        (1.0, 0.75),
        Some(7),
        None,
    ),
    seg(
        11,
        (11, Vec3::new(0.0, 0.0, 0.005)),
        (11, Vec3::new(0.0, -0.045, 0.0)),
        (0.03, 0.022),
        (1.0, 0.75),
        Some(8),
        None,
    ),
];

/// A skinned triangle mesh in the internal frame, bind pose = rest pose.
#[derive(Debug, Clone)]
pub struct BodyMesh {
    /// Vertices in the rest pose, metres.
    pub positions: Vec<Vec3>,
    /// Unit vertex normals in the rest pose.
    pub normals: Vec<Vec3>,
    /// Up to four joints per vertex, indices into the joints24 order (= the
    /// GLB's `skin.joints` order); unused slots are 0 with weight 0.
    pub joints: Vec<[u8; 4]>,
    /// The joints' weights, summing to 1.
    pub weights: Vec<[f32; 4]>,
    /// Triangles, three vertex indices each.
    pub indices: Vec<u32>,
    /// Joint positions of the bind (rest) pose.
    bind: [Vec3; JOINT_COUNT],
}

fn smoothstep(edge0: f32, edge1: f32, x: f32) -> f32 {
    let t = ((x - edge0) / (edge1 - edge0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Cross-section axes for a segment along `d`: width along the body's x
/// (or y for segments that run along x), depth completing the frame.
fn cross_section_axes(d: Vec3) -> (Vec3, Vec3) {
    let reference = if d.x.abs() < 0.9 {
        Vec3::X
    } else {
        Vec3::NEG_Y
    };
    let a1 = (reference - reference.dot(d) * d).normalize();
    let a2 = d.cross(a1);
    (a1, a2)
}

impl BodyMesh {
    /// The body for `skeleton`'s rest pose; empty (no vertices) for a
    /// skeleton whose joints all coincide.
    pub fn new(skeleton: &Skeleton) -> Self {
        let rest = skeleton.rest_positions();
        let scale = skeleton.size_factor();
        let mut mesh = BodyMesh {
            positions: Vec::new(),
            normals: Vec::new(),
            joints: Vec::new(),
            weights: Vec::new(),
            indices: Vec::new(),
            bind: rest,
        };
        // Ring counts come from the default body, so every body has the
        // same vertices, only placed along its own bones.
        let default_rest = Skeleton::default_body().rest_positions();
        for segment in &SEGMENTS {
            let default_length = (default_rest[segment.end.0] + segment.end.1
                - default_rest[segment.start.0]
                - segment.start.1)
                .length();
            let body_rings = ((default_length / 0.025).ceil() as usize).clamp(3, 24);
            mesh.add_segment(segment, &rest, scale, body_rings);
        }
        mesh.compute_normals();
        mesh
    }

    fn add_segment(
        &mut self,
        s: &Segment,
        rest: &[Vec3; JOINT_COUNT],
        scale: f32,
        body_rings: usize,
    ) {
        let start = rest[s.start.0] + s.start.1 * scale;
        let end = rest[s.end.0] + s.end.1 * scale;
        let axis = end - start;
        let length = axis.length();
        // A degenerate skeleton (coincident joints) gets no capsule there.
        let Some(d) = axis.try_normalize() else {
            return;
        };
        let (a1, a2) = cross_section_axes(d);
        let (r0, r1) = (s.radius.0 * scale, s.radius.1 * scale);
        let zone = (0.3 * length).min(0.07 * scale).max(1e-4);

        // Rings as (centre, radius) from the start pole to the end pole.
        let mut rings: Vec<(Vec3, f32)> = Vec::new();
        for i in 1..=CAP_RINGS {
            let phi = std::f32::consts::FRAC_PI_2 * (1.0 - i as f32 / (CAP_RINGS as f32 + 1.0));
            rings.push((start - d * (r0 * phi.sin()), r0 * phi.cos()));
        }
        for i in 0..=body_rings {
            let u = i as f32 / body_rings as f32;
            rings.push((start + axis * u, r0 + (r1 - r0) * u));
        }
        for i in 1..=CAP_RINGS {
            let phi = std::f32::consts::FRAC_PI_2 * i as f32 / (CAP_RINGS as f32 + 1.0);
            rings.push((end + d * (r1 * phi.sin()), r1 * phi.cos()));
        }
        let poles = [start - d * r0, end + d * r1];

        let base = self.positions.len() as u32;
        for (centre, radius) in &rings {
            for k in 0..RING_SEGMENTS {
                let theta = std::f32::consts::TAU * k as f32 / RING_SEGMENTS as f32;
                let radial = a1 * (theta.cos() * s.shape.0) + a2 * (theta.sin() * s.shape.1);
                self.push_vertex(*centre + radial * *radius, s, start, d, length, zone);
            }
        }
        for pole in poles {
            self.push_vertex(pole, s, start, d, length, zone);
        }
        let ring_count = rings.len() as u32;
        let n = RING_SEGMENTS as u32;
        let vertex = |ring: u32, k: u32| base + ring * n + k % n;
        for ring in 0..ring_count - 1 {
            for k in 0..n {
                let (a, b) = (vertex(ring, k), vertex(ring, k + 1));
                let (c, e) = (vertex(ring + 1, k + 1), vertex(ring + 1, k));
                self.indices.extend([a, b, c, a, c, e]);
            }
        }
        let (bottom, top) = (base + ring_count * n, base + ring_count * n + 1);
        for k in 0..n {
            self.indices
                .extend([bottom, vertex(0, k + 1), vertex(0, k)]);
            self.indices.extend([
                top,
                vertex(ring_count - 1, k),
                vertex(ring_count - 1, k + 1),
            ]);
        }
    }

    fn push_vertex(&mut self, p: Vec3, s: &Segment, start: Vec3, d: Vec3, length: f32, zone: f32) {
        let along = (p - start).dot(d);
        let w_start = s
            .blend_start
            .map_or(0.0, |_| 0.5 * (1.0 - smoothstep(-zone, zone, along)));
        let w_end = s
            .blend_end
            .map_or(0.0, |_| 0.5 * smoothstep(-zone, zone, along - length));
        let mut joints = [0u8; 4];
        let mut weights = [0.0f32; 4];
        // Joint indices are below JOINT_COUNT = 24, so they fit in a byte.
        joints[0] = s.owner as u8;
        let mut slot = 1;
        for (joint, w) in [(s.blend_start, w_start), (s.blend_end, w_end)] {
            if let Some(j) = joint.filter(|_| w > 0.0) {
                joints[slot] = j as u8;
                weights[slot] = w;
                slot += 1;
            }
        }
        // The owner takes the rest, so the weights sum to 1 in f32 as well.
        weights[0] = 1.0 - weights[1..].iter().sum::<f32>();
        self.positions.push(p);
        self.joints.push(joints);
        self.weights.push(weights);
    }

    /// Smooth normals: area-weighted face normals summed per vertex (each
    /// capsule is closed and shares its ring vertices, so this is smooth).
    fn compute_normals(&mut self) {
        let mut normals = vec![Vec3::ZERO; self.positions.len()];
        for tri in self.indices.chunks_exact(3) {
            let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| i as usize);
            let n = (self.positions[b] - self.positions[a])
                .cross(self.positions[c] - self.positions[a]);
            for v in [a, b, c] {
                normals[v] += n;
            }
        }
        self.normals = normals
            .into_iter()
            .map(|n| n.try_normalize().unwrap_or(Vec3::Z))
            .collect();
    }

    /// The vertices in a pose: `joints`, the joints' world positions, and
    /// `global`, their global rotations (the palms turn with the wrists).
    /// Linear blend skinning, as a glTF viewer draws the GLB: each joint
    /// carries a vertex rigidly from the bind pose,
    /// `v' = Σ w_j (p_j + R_j (v − b_j))`.
    pub fn posed(
        &self,
        joints: &[Vec3; JOINT_COUNT],
        global: &[Quat; ROTATED_JOINT_COUNT],
    ) -> Vec<Vec3> {
        let rotation = |j: usize| {
            if j < ROTATED_JOINT_COUNT {
                global[j]
            } else {
                global[PARENTS[j] as usize]
            }
        };
        self.positions
            .iter()
            .zip(self.joints.iter().zip(&self.weights))
            .map(|(&v, (js, ws))| {
                js.iter()
                    .zip(ws)
                    .filter(|(_, w)| **w > 0.0)
                    .map(|(&j, &w)| {
                        let j = usize::from(j);
                        (joints[j] + rotation(j) * (v - self.bind[j])) * w
                    })
                    .sum()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_body_has_the_same_vertices_and_triangles() {
        let default = BodyMesh::new(&Skeleton::default_body());
        let mut long_arms = Skeleton::scaled(1.6).expect("a valid height");
        for j in [18, 19, 20, 21] {
            long_arms.rest_offsets[j] *= 1.4;
        }
        for body in [Skeleton::scaled(1.95).expect("a valid height"), long_arms] {
            let mesh = BodyMesh::new(&body);
            assert_eq!(mesh.positions.len(), default.positions.len());
            assert_eq!(mesh.indices, default.indices);
        }
    }

    #[test]
    fn the_rest_pose_moved_is_the_mesh_moved_and_a_bent_elbow_carries_the_forearm() {
        let body = Skeleton::default_body();
        let mesh = BodyMesh::new(&body);
        let identity = [Quat::IDENTITY; ROTATED_JOINT_COUNT];
        let shift = Vec3::new(0.3, -1.0, 0.2);
        let rest = body.rest_positions();
        let posed = mesh.posed(
            &body.positions_from_global(rest[0] + shift, &identity),
            &identity,
        );
        assert_eq!(posed.len(), mesh.positions.len());
        for (a, b) in posed.iter().zip(&mesh.positions) {
            assert!(a.distance(*b + shift) < 1e-5, "{a} vs {b}");
        }
        // The left elbow (18) bent 90° about z: its forearm and hand turn
        // about the elbow; vertices it carries alone move rigidly with it.
        let mut bent = identity;
        let q = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        for j in [18, 20] {
            bent[j] = q;
        }
        let joints = body.positions_from_global(rest[0], &bent);
        let posed = mesh.posed(&joints, &bent);
        let mut rigid = 0;
        for (i, v) in mesh.positions.iter().enumerate() {
            if mesh.joints[i][0] == 18 && mesh.weights[i][0] == 1.0 {
                let expected = rest[18] + q * (*v - rest[18]);
                assert!(posed[i].distance(expected) < 1e-5);
                rigid += 1;
            } else if mesh.weights[i]
                .iter()
                .zip(mesh.joints[i])
                .all(|(w, j)| *w == 0.0 || ![18, 20, 22].contains(&j))
            {
                assert!(posed[i].distance(*v) < 1e-5, "vertex {i} off the arm moved");
            }
        }
        assert!(rigid > 50);
    }

    #[test]
    fn weights_are_normalized_and_at_most_three() {
        let mesh = BodyMesh::new(&Skeleton::default_body());
        assert!(mesh.positions.len() > 3000);
        for (w, j) in mesh.weights.iter().zip(&mesh.joints) {
            assert_eq!(w.iter().sum::<f32>(), 1.0);
            assert!(w.iter().all(|&x| (0.0..=1.0).contains(&x)));
            assert_eq!(w[3], 0.0);
            for k in 1..4 {
                if w[k] == 0.0 {
                    assert_eq!(j[k], 0, "unused slot must point at joint 0");
                }
            }
        }
    }

    #[test]
    fn normals_point_away_from_the_bones() {
        let body = Skeleton::default_body();
        let mesh = BodyMesh::new(&body);
        let rest = body.rest_positions();
        // Vertices carried fully by the left elbow lie on the forearm: their
        // normals point away from the forearm's axis.
        let (e, w) = (rest[18], rest[20]);
        let d = (w - e).normalize();
        let mut checked = 0;
        for (i, p) in mesh.positions.iter().enumerate() {
            if mesh.joints[i][0] == 18 && mesh.weights[i][0] == 1.0 {
                let t = (*p - e).dot(d);
                if t > 0.02 && t < 0.2 {
                    let radial = *p - (e + d * t);
                    assert!(mesh.normals[i].dot(radial.normalize()) > 0.7);
                    checked += 1;
                }
            }
        }
        assert!(checked > 50);
    }
}
