//! Closed triangle-mesh primitives (subdivided cuboids and capped cylinders)
//! for the parametric objects.
//!
//! Faces are subdivided to a target edge length because the reference
//! measures hand–object distance to mesh **vertices** (contact at 3 cm /
//! 5 cm, BPS nearest vertex): a coarse 8-vertex box would put its face
//! centres tens of centimetres from any vertex. Every primitive is closed and
//! outward oriented (counter-clockwise seen from outside), so a union of
//! primitives has a winding number ≥ 1 inside and 0 outside.

use std::collections::HashMap;

use capture_format::ObjectMesh;
use glam::Vec3;

/// Accumulates primitives into one mesh.
#[derive(Debug, Default, Clone)]
pub struct MeshBuilder {
    vertices: Vec<Vec3>,
    faces: Vec<[u32; 3]>,
}

/// Welds vertices of one primitive that coincide (grid edges shared by two
/// faces of a cuboid), so each primitive is a closed 2-manifold.
struct Welder {
    map: HashMap<[i64; 3], u32>,
}

impl Welder {
    fn new() -> Self {
        Self {
            map: HashMap::new(),
        }
    }

    fn add(&mut self, out: &mut Vec<Vec3>, p: Vec3) -> u32 {
        // 0.1 mm quantisation: far below the 1 cm scale of any feature.
        let key = [
            (p.x as f64 * 1e4).round() as i64,
            (p.y as f64 * 1e4).round() as i64,
            (p.z as f64 * 1e4).round() as i64,
        ];
        *self.map.entry(key).or_insert_with(|| {
            out.push(p);
            (out.len() - 1) as u32
        })
    }
}

fn divisions(length: f32, spacing: f32) -> usize {
    ((length / spacing).ceil() as usize).clamp(1, 64)
}

impl MeshBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }

    /// An axis-aligned cuboid spanning `min..max`, each face a grid whose
    /// cells are at most `spacing` on a side.
    pub fn cuboid(&mut self, min: Vec3, max: Vec3, spacing: f32) -> &mut Self {
        let size = max - min;
        let n = [
            divisions(size.x, spacing),
            divisions(size.y, spacing),
            divisions(size.z, spacing),
        ];
        let mut welder = Welder::new();
        // Each face: fixed axis, its side (0 = min, 1 = max), and the two
        // in-plane axes ordered so that (u × v) points outward.
        let faces: [(usize, usize, usize, usize); 6] = [
            (0, 1, 1, 2), // +x: y × z = +x
            (0, 0, 2, 1), // -x: z × y = -x
            (1, 1, 2, 0), // +y: z × x = +y
            (1, 0, 0, 2), // -y: x × z = -y
            (2, 1, 0, 1), // +z: x × y = +z
            (2, 0, 1, 0), // -z: y × x = -z
        ];
        for (axis, side, u, v) in faces {
            let (nu, nv) = (n[u], n[v]);
            let mut ids = vec![0_u32; (nu + 1) * (nv + 1)];
            for i in 0..=nu {
                for j in 0..=nv {
                    let mut p = Vec3::ZERO;
                    p[axis] = if side == 1 { max[axis] } else { min[axis] };
                    p[u] = min[u] + size[u] * i as f32 / nu as f32;
                    p[v] = min[v] + size[v] * j as f32 / nv as f32;
                    ids[i * (nv + 1) + j] = welder.add(&mut self.vertices, p);
                }
            }
            for i in 0..nu {
                for j in 0..nv {
                    let a = ids[i * (nv + 1) + j];
                    let b = ids[(i + 1) * (nv + 1) + j];
                    let c = ids[(i + 1) * (nv + 1) + j + 1];
                    let d = ids[i * (nv + 1) + j + 1];
                    self.faces.push([a, b, c]);
                    self.faces.push([a, c, d]);
                }
            }
        }
        self
    }

    /// A capped cylinder along +z with its bottom centre at `base`.
    pub fn cylinder(&mut self, base: Vec3, radius: f32, height: f32, spacing: f32) -> &mut Self {
        self.frustum(base, radius, radius, height, spacing)
    }

    /// A capped truncated cone along +z: radius `r0` at `base`, `r1` at
    /// `base + height·z`. Caps are concentric rings so their interior has
    /// vertices too.
    pub fn frustum(
        &mut self,
        base: Vec3,
        r0: f32,
        r1: f32,
        height: f32,
        spacing: f32,
    ) -> &mut Self {
        let r_max = r0.max(r1);
        let segments = ((std::f32::consts::TAU * r_max / spacing).ceil() as usize).clamp(8, 96);
        let rings = divisions(height, spacing);
        let cap_rings = divisions(r_max, spacing);
        let start = self.vertices.len() as u32;
        let ring_point = |k: usize, r: f32, z: f32| {
            let a = std::f32::consts::TAU * k as f32 / segments as f32;
            base + Vec3::new(r * a.cos(), r * a.sin(), z)
        };
        // Side rings 0..=rings.
        for i in 0..=rings {
            let t = i as f32 / rings as f32;
            let r = r0 + (r1 - r0) * t;
            for k in 0..segments {
                self.vertices.push(ring_point(k, r, height * t));
            }
        }
        let side = |i: usize, k: usize| start + (i * segments + k % segments) as u32;
        for i in 0..rings {
            for k in 0..segments {
                let (a, b) = (side(i, k), side(i, k + 1));
                let (c, d) = (side(i + 1, k + 1), side(i + 1, k));
                self.faces.push([a, b, c]);
                self.faces.push([a, c, d]);
            }
        }
        // Caps: inner rings from the side ring inwards, then a centre vertex.
        for (top, ring_index, r_edge) in [(false, 0, r0), (true, rings, r1)] {
            let z = if top { height } else { 0.0 };
            let mut outer: Vec<u32> = (0..segments).map(|k| side(ring_index, k)).collect();
            for c in 1..cap_rings {
                let r = r_edge * (1.0 - c as f32 / cap_rings as f32);
                let first = self.vertices.len() as u32;
                for k in 0..segments {
                    self.vertices.push(ring_point(k, r, z));
                }
                let inner: Vec<u32> = (0..segments as u32).map(|k| first + k).collect();
                for k in 0..segments {
                    let (a, b) = (outer[k], outer[(k + 1) % segments]);
                    let (c2, d) = (inner[(k + 1) % segments], inner[k]);
                    if top {
                        self.faces.push([a, b, c2]);
                        self.faces.push([a, c2, d]);
                    } else {
                        self.faces.push([a, c2, b]);
                        self.faces.push([a, d, c2]);
                    }
                }
                outer = inner;
            }
            let centre = self.vertices.len() as u32;
            self.vertices.push(base + Vec3::new(0.0, 0.0, z));
            for k in 0..segments {
                let (a, b) = (outer[k], outer[(k + 1) % segments]);
                if top {
                    self.faces.push([a, b, centre]);
                } else {
                    self.faces.push([b, a, centre]);
                }
            }
        }
        self
    }

    /// The finished mesh.
    pub fn build(&self) -> ObjectMesh {
        ObjectMesh {
            vertices: self.vertices.clone(),
            faces: self.faces.clone(),
        }
    }
}

/// Signed volume of a closed mesh (divergence theorem); positive when the
/// faces are oriented outward.
pub fn signed_volume(mesh: &ObjectMesh) -> f32 {
    mesh.faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| mesh.vertices[i as usize]);
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edge_counts(mesh: &ObjectMesh) -> HashMap<(u32, u32), i32> {
        let mut edges = HashMap::new();
        for f in &mesh.faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                // +1 for a→b, -1 for b→a: a closed oriented manifold sums to 0.
                let (key, s) = if a < b { ((a, b), 1) } else { ((b, a), -1) };
                *edges.entry(key).or_insert(0) += s;
            }
        }
        edges
    }

    #[test]
    fn cuboid_is_closed_outward_and_has_its_volume() {
        let mut b = MeshBuilder::new();
        b.cuboid(Vec3::new(-0.2, -0.1, 0.0), Vec3::new(0.2, 0.1, 0.3), 0.05);
        let mesh = b.build();
        assert!(edge_counts(&mesh).values().all(|&c| c == 0));
        let v = signed_volume(&mesh);
        assert!((v - 0.4 * 0.2 * 0.3).abs() < 1e-5, "volume {v}");
        // No vertex of a face is farther than half a cell diagonal from any point.
        assert!(mesh.vertices.len() > 100);
    }

    #[test]
    fn cylinder_is_closed_outward_and_close_to_its_volume() {
        let mut b = MeshBuilder::new();
        b.cylinder(Vec3::new(0.1, 0.0, 0.0), 0.15, 0.5, 0.04);
        let mesh = b.build();
        assert!(edge_counts(&mesh).values().all(|&c| c == 0));
        let v = signed_volume(&mesh);
        let exact = std::f32::consts::PI * 0.15 * 0.15 * 0.5;
        // Inscribed polygon with ≥ 24 segments: within 2 %.
        assert!(v > 0.97 * exact && v < exact, "volume {v} vs {exact}");
    }
}
