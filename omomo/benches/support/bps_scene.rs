//! The BPS benchmark scene, shared by the `bps` and `denoiser` benches and
//! written with the same formulas as `tools/bench_bps.py`.

use glam::{Quat, Vec3};

/// Frames encoded.
pub const FRAMES: usize = 120;
const RINGS: usize = 250;
const SEGMENTS: usize = 200;

/// A bumpy ellipsoid, 0.7 × 0.5 × 0.4 m, 50 000 vertices on a (θ, φ) grid.
pub fn mesh() -> Vec<Vec3> {
    let mut vertices = Vec::with_capacity(RINGS * SEGMENTS);
    for i in 0..RINGS {
        let theta = std::f64::consts::PI * (i as f64 + 0.5) / RINGS as f64;
        for j in 0..SEGMENTS {
            let phi = 2.0 * std::f64::consts::PI * j as f64 / SEGMENTS as f64;
            let bump = 1.0 + 0.05 * (5.0 * phi).sin() * (3.0 * theta).sin();
            vertices.push(
                glam::DVec3::new(
                    0.35 * bump * theta.sin() * phi.cos(),
                    0.25 * bump * theta.sin() * phi.sin(),
                    0.2 * bump * theta.cos() + 0.2,
                )
                .as_vec3(),
            );
        }
    }
    vertices
}

/// A slow tumble and drift, frame `k`.
pub fn pose(k: usize) -> (Quat, Vec3) {
    let k = k as f32;
    let axis = Vec3::new((0.1 * k).sin(), (0.07 * k).cos(), 0.5).normalize();
    (
        Quat::from_axis_angle(axis, 0.05 * k),
        Vec3::new(0.01 * k, 0.5, 0.8),
    )
}
