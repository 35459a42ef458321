//! Human–object penetration (`compute_collision` of the reference, §7):
//! a frame penetrates when some body point is inside the object deeper than
//! 4 cm; collision % is the share of such frames, depth the mean over those
//! frames of the mean depth of the points deeper than 4 cm.
//!
//! The reference samples a precomputed 256³ SDF of each object. Here the
//! signed distance is exact on the object's triangle mesh: the unsigned
//! distance to the nearest triangle, negative where the generalised winding
//! number (Jacobson et al. 2013, the sum of signed solid angles) is ≥ ½ —
//! right for closed meshes and for unions of overlapping closed parts, which
//! is what the generator builds.
//!
//! Body points: this crate has no body mesh (SMPL-X is not shipped and
//! motion-format's capsule mesh is internal), so the body surface is
//! approximated by [`body_points`]: rings around every bone.

use glam::{Quat, Vec3};

use super::metrics::Joints;

/// A triangle mesh with precomputed bounds.
#[derive(Debug, Clone)]
pub struct ClosedMesh {
    vertices: Vec<Vec3>,
    faces: Vec<[u32; 3]>,
    min: Vec3,
    max: Vec3,
}

fn solid_angle(a: Vec3, b: Vec3, c: Vec3) -> f32 {
    // Van Oosterom & Strackee (1983).
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    2.0 * num.atan2(den)
}

fn point_triangle_distance(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> f32 {
    // Ericson, Real-Time Collision Detection, 5.1.5.
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return p.distance(a);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return p.distance(b);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return p.distance(a + ab * (d1 / (d1 - d3)));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return p.distance(c);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return p.distance(a + ac * (d2 / (d2 - d6)));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return p.distance(b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))));
    }
    let denom = 1.0 / (va + vb + vc);
    p.distance(a + ab * (vb * denom) + ac * (vc * denom))
}

impl ClosedMesh {
    /// A mesh from vertices and triangles (object frame).
    pub fn new(vertices: Vec<Vec3>, faces: Vec<[u32; 3]>) -> Self {
        let (min, max) = vertices.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), v| (lo.min(*v), hi.max(*v)),
        );
        Self {
            vertices,
            faces,
            min,
            max,
        }
    }

    fn triangle(&self, f: &[u32; 3]) -> Option<[Vec3; 3]> {
        Some([
            *self.vertices.get(f[0] as usize)?,
            *self.vertices.get(f[1] as usize)?,
            *self.vertices.get(f[2] as usize)?,
        ])
    }

    /// Generalised winding number at `p` (1 inside a closed outward mesh,
    /// 0 outside).
    pub fn winding_number(&self, p: Vec3) -> f32 {
        let total: f32 = self
            .faces
            .iter()
            .filter_map(|f| self.triangle(f))
            .map(|[a, b, c]| solid_angle(a - p, b - p, c - p))
            .sum();
        total / (4.0 * std::f32::consts::PI)
    }

    /// Whether `p` is inside (winding number ≥ ½); points outside the bounds
    /// are outside without any triangle test.
    pub fn contains(&self, p: Vec3) -> bool {
        if p.cmplt(self.min).any() || p.cmpgt(self.max).any() {
            return false;
        }
        self.winding_number(p) >= 0.5
    }

    /// Signed distance to the surface: negative inside.
    pub fn signed_distance(&self, p: Vec3) -> f32 {
        let d = self
            .faces
            .iter()
            .filter_map(|f| self.triangle(f))
            .map(|[a, b, c]| point_triangle_distance(p, a, b, c))
            .fold(f32::INFINITY, f32::min);
        if self.contains(p) { -d } else { d }
    }
}

/// Penetration statistics of a sequence.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Collision {
    /// Share of frames with a point deeper than the threshold, percent.
    pub percent: f32,
    /// Mean over those frames of the mean depth of the deep points, metres.
    pub depth_m: f32,
}

/// Penetration depth threshold of the reference, metres.
pub const PENETRATION_M: f32 = 0.04;

/// Collision of body points `points[t]` (world) with `mesh` moved by
/// `poses[t]` (object-to-world).
pub fn collision(points: &[Vec<Vec3>], mesh: &ClosedMesh, poses: &[(Quat, Vec3)]) -> Collision {
    let n = points.len().min(poses.len());
    if n == 0 {
        return Collision::default();
    }
    let (mut frames, mut depth_sum) = (0usize, 0.0_f64);
    for t in 0..n {
        let (q, tr) = poses[t];
        let inv = q.inverse();
        let deep: Vec<f32> = points[t]
            .iter()
            .map(|p| inv * (*p - tr))
            .filter(|p| mesh.contains(*p))
            .map(|p| -mesh.signed_distance(p))
            .filter(|d| *d > PENETRATION_M)
            .collect();
        if !deep.is_empty() {
            frames += 1;
            depth_sum += (deep.iter().sum::<f32>() / deep.len() as f32) as f64;
        }
    }
    Collision {
        percent: 100.0 * frames as f32 / n as f32,
        depth_m: if frames == 0 {
            0.0
        } else {
            (depth_sum / frames as f64) as f32
        },
    }
}

/// Approximate body surface: 8 points on a ring around each bone at 3
/// positions along it, with a radius per body part (torso 11 cm, upper legs
/// 7 cm, lower legs and upper arms 5 cm, forearms and hands 4 cm, head 9 cm).
pub fn body_points(j: &Joints) -> Vec<Vec3> {
    const BONES: [(usize, usize, f32); 21] = [
        (0, 3, 0.11),
        (3, 6, 0.11),
        (6, 9, 0.11),
        (9, 12, 0.09),
        (12, 15, 0.09),
        (0, 1, 0.08),
        (0, 2, 0.08),
        (1, 4, 0.07),
        (2, 5, 0.07),
        (4, 7, 0.05),
        (5, 8, 0.05),
        (7, 10, 0.04),
        (8, 11, 0.04),
        (9, 13, 0.06),
        (9, 14, 0.06),
        (16, 18, 0.05),
        (17, 19, 0.05),
        (18, 20, 0.04),
        (19, 21, 0.04),
        (20, 22, 0.035),
        (21, 23, 0.035),
    ];
    let mut out = Vec::with_capacity(BONES.len() * 24);
    for (a, b, r) in BONES {
        let (pa, pb) = (j[a], j[b]);
        let axis = (pb - pa).normalize_or_zero();
        let u = axis.any_orthonormal_vector();
        let v = axis.cross(u);
        for s in [0.2_f32, 0.5, 0.8] {
            let c = pa.lerp(pb, s);
            for k in 0..8 {
                let ang = std::f32::consts::TAU * k as f32 / 8.0;
                out.push(c + (u * ang.cos() + v * ang.sin()) * r);
            }
        }
    }
    out
}
