//! The reference BPS basis equals numpy's `sample_sphere_uniform(1024, 3, 1.0,
//! 13)` (fixture from `tools/gen_bps_fixture.py`).

use omomo::bps::{BpsBasis, REFERENCE_POINT_COUNT};
use omomo::rng::LegacyRandomState;
use serde::Deserialize;

#[derive(Deserialize)]
struct BasisFixture {
    n_points: usize,
    basis: Vec<f64>,
    first_normals_bits: Vec<u64>,
    first_uniforms_bits: Vec<u64>,
    first_u32: Vec<u64>,
}

fn fixture() -> BasisFixture {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/bps/basis_seed13.json"
    );
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

#[test]
fn raw_mt19937_outputs_match_numpy_seed_13() {
    let fx = fixture();
    let mut rng = LegacyRandomState::seed(13);
    let ours: Vec<u64> = (0..fx.first_u32.len())
        .map(|_| u64::from(rng.next_u32()))
        .collect();
    assert_eq!(ours, fx.first_u32);
}

#[test]
fn normal_and_uniform_draws_match_numpy_bit_for_bit() {
    let fx = fixture();
    let mut rng = LegacyRandomState::seed(13);
    for (i, want) in fx.first_normals_bits.iter().enumerate() {
        let got = rng.normal(0.0, 1.0);
        let want = f64::from_bits(*want);
        assert_eq!(
            got.to_bits(),
            want.to_bits(),
            "normal draw {i}: {got} vs {want}"
        );
    }
    let mut rng = LegacyRandomState::seed(13);
    for (i, want) in fx.first_uniforms_bits.iter().enumerate() {
        let got = rng.uniform(0.0, 1.0);
        let want = f64::from_bits(*want);
        assert_eq!(
            got.to_bits(),
            want.to_bits(),
            "uniform draw {i}: {got} vs {want}"
        );
    }
}

#[test]
fn reference_basis_matches_numpy_to_f32_rounding() {
    let fx = fixture();
    let basis = BpsBasis::reference();
    assert_eq!(basis.len(), REFERENCE_POINT_COUNT);
    assert_eq!(fx.n_points, REFERENCE_POINT_COUNT);
    assert_eq!(fx.basis.len(), 3 * REFERENCE_POINT_COUNT);
    let mut worst = 0.0f64;
    for (j, p) in basis.points().iter().enumerate() {
        for k in 0..3 {
            let err = (f64::from(p[k]) - fx.basis[3 * j + k]).abs();
            worst = worst.max(err);
        }
    }
    // f32 rounding alone is at most 3e-8 for coordinates below 1.
    assert!(worst <= 1e-7, "max abs difference {worst}");
}

#[test]
fn reference_basis_fills_the_unit_ball_uniformly() {
    let basis = BpsBasis::reference();
    let radii: Vec<f32> = basis.points().iter().map(|p| p.length()).collect();
    assert!(radii.iter().all(|r| *r < 1.0 && *r > 0.0));
    let mean = radii.iter().sum::<f32>() / radii.len() as f32;
    // A uniform ball has E[r] = 3/4.
    assert!((mean - 0.75).abs() < 0.01, "mean radius {mean}");
}

#[test]
fn other_seeds_give_other_bases() {
    let a = BpsBasis::sample_ball_uniform(16, 1.0, 13);
    let b = BpsBasis::sample_ball_uniform(16, 1.0, 14);
    assert_ne!(a, b);
    let scaled = BpsBasis::sample_ball_uniform(16, 2.0, 13);
    for (p, q) in a.points().iter().zip(scaled.points()) {
        assert!((*p * 2.0 - *q).length() < 1e-6);
    }
}
