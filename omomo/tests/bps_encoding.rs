//! BPS encoding: the one-tree encoder equals exhaustive search and numpy.

use glam::{Quat, Vec3};
use omomo::bps::{BpsBasis, BpsEncoder, BpsError, encode_frames, encode_frames_brute_force};
use serde::Deserialize;

#[derive(Deserialize)]
struct FrameFixture {
    rotation_xyzw: [f32; 4],
    translation: [f32; 3],
    centroid: [f64; 3],
    deltas: Vec<f32>,
}

#[derive(Deserialize)]
struct EncodingFixture {
    vertices: Vec<f32>,
    frames: Vec<FrameFixture>,
}

fn fixture() -> EncodingFixture {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/bps/encoding_small.json"
    );
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// A deterministic pseudo-random generator for test data (xorshift).
struct TestRng(u64);
impl TestRng {
    fn next_f32(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn symmetric(&mut self) -> f32 {
        2.0 * self.next_f32() - 1.0
    }
}

fn random_mesh(rng: &mut TestRng, n: usize) -> Vec<Vec3> {
    (0..n)
        .map(|_| {
            Vec3::new(
                0.4 * rng.symmetric(),
                0.25 * rng.symmetric(),
                0.2 * rng.symmetric() + 0.3,
            )
        })
        .collect()
}

fn random_poses(rng: &mut TestRng, n: usize) -> Vec<(Quat, Vec3)> {
    (0..n)
        .map(|_| {
            let axis = Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric()).normalize();
            let q = Quat::from_axis_angle(axis, 3.0 * rng.symmetric());
            let t = Vec3::new(3.0 * rng.symmetric(), 3.0 * rng.symmetric(), rng.next_f32());
            (q, t)
        })
        .collect()
}

/// Per basis point: the deltas agree, or both vertices are equally near (a
/// tie, where either answer is right). Returns the number of ties.
fn assert_same_features(ours: &[f32], reference: &[f32], tol: f32, what: &str) -> usize {
    assert_eq!(ours.len(), reference.len(), "{what}: length");
    let mut ties = 0;
    for (j, (a, b)) in ours
        .chunks_exact(3)
        .zip(reference.chunks_exact(3))
        .enumerate()
    {
        let a = Vec3::from_slice(a);
        let b = Vec3::from_slice(b);
        if (a - b).abs().max_element() > tol {
            assert!(
                (a.length() - b.length()).abs() <= tol,
                "{what}: point {j}: {a} vs {b} (distances {} vs {})",
                a.length(),
                b.length()
            );
            ties += 1;
        }
    }
    ties
}

#[test]
fn encoding_matches_numpy_fixture_within_1e5() {
    let fx = fixture();
    let vertices: Vec<Vec3> = fx.vertices.chunks_exact(3).map(Vec3::from_slice).collect();
    let poses: Vec<(Quat, Vec3)> = fx
        .frames
        .iter()
        .map(|f| {
            (
                Quat::from_array(f.rotation_xyzw),
                Vec3::from_array(f.translation),
            )
        })
        .collect();
    let features = encode_frames(&BpsBasis::reference(), &vertices, &poses).expect("encode");
    assert_eq!(features.frame_count(), 3);
    assert_eq!(features.feature_dim, 3072);
    let mut ties = 0;
    for (t, frame) in fx.frames.iter().enumerate() {
        let c = features.centroids[t];
        for k in 0..3 {
            assert!(
                (f64::from(c[k]) - frame.centroid[k]).abs() < 1e-5,
                "frame {t} centroid {c}"
            );
        }
        let ours = features.frame(t).expect("frame in range");
        ties += assert_same_features(ours, &frame.deltas, 1e-5, &format!("frame {t}"));
    }
    assert!(ties <= 3, "{ties} near-ties out of 3072 points");
}

#[test]
fn tree_encoder_equals_brute_force_on_random_meshes() {
    let mut rng = TestRng(0x9e37_79b9_7f4a_7c15);
    let basis = BpsBasis::reference();
    for n in [1usize, 7, 33, 500, 3000] {
        let mesh = random_mesh(&mut rng, n);
        let poses = random_poses(&mut rng, 4);
        let fast = encode_frames(&basis, &mesh, &poses).expect("tree");
        let slow = encode_frames_brute_force(&basis, &mesh, &poses).expect("brute force");
        for t in 0..poses.len() {
            assert!((fast.centroids[t] - slow.centroids[t]).length() < 1e-5);
            let ties = assert_same_features(
                fast.frame(t).expect("frame"),
                slow.frame(t).expect("frame"),
                1e-5,
                &format!("n={n} frame {t}"),
            );
            assert!(ties < 20, "n={n}: {ties} ties");
        }
    }
}

#[test]
fn identical_vertices_and_flat_faces_do_not_break_the_tree() {
    // An axis-aligned grid: thousands of vertices share each coordinate value,
    // and every vertex appears twice (split normals in real meshes).
    let mut mesh = Vec::new();
    for i in 0..20 {
        for j in 0..20 {
            for k in [0.0f32, 0.3] {
                let v = Vec3::new(i as f32 * 0.02, j as f32 * 0.02, k);
                mesh.push(v);
                mesh.push(v);
            }
        }
    }
    let basis = BpsBasis::sample_ball_uniform(256, 1.0, 13);
    let poses = vec![
        (Quat::IDENTITY, Vec3::ZERO),
        (Quat::from_rotation_z(0.5), Vec3::X),
    ];
    let fast = encode_frames(&basis, &mesh, &poses).expect("tree");
    let slow = encode_frames_brute_force(&basis, &mesh, &poses).expect("brute force");
    for t in 0..2 {
        assert_same_features(fast.frame(t).unwrap(), slow.frame(t).unwrap(), 1e-5, "grid");
    }
}

#[test]
fn features_follow_rotation_but_not_translation() {
    let mut rng = TestRng(42);
    let mesh = random_mesh(&mut rng, 400);
    let basis = BpsBasis::reference();
    let encoder = BpsEncoder::new(&basis, &mesh).expect("encoder");
    let q = Quat::from_rotation_z(1.0);
    let out = encoder
        .encode(&[
            (q, Vec3::ZERO),
            (q, Vec3::new(5.0, -3.0, 1.0)),
            (Quat::IDENTITY, Vec3::ZERO),
        ])
        .expect("encode");
    // Translating the object moves the centroid and leaves the deltas.
    assert!((out.centroids[1] - out.centroids[0] - Vec3::new(5.0, -3.0, 1.0)).length() < 1e-5);
    assert_same_features(
        out.frame(0).unwrap(),
        out.frame(1).unwrap(),
        1e-5,
        "translated",
    );
    // Rotating it changes the deltas (the basis is not rotated with it).
    let moved: usize = out
        .frame(0)
        .unwrap()
        .iter()
        .zip(out.frame(2).unwrap())
        .filter(|(a, b)| (*a - *b).abs() > 1e-3)
        .count();
    assert!(
        moved > 1000,
        "only {moved} of 3072 features changed under rotation"
    );
    // Every delta points from the basis point to a mesh vertex.
    let c = out.centroids[2];
    for (b, d) in basis
        .points()
        .iter()
        .zip(out.frame(2).unwrap().chunks_exact(3))
    {
        let x = *b + c + Vec3::from_slice(d);
        let nearest = mesh
            .iter()
            .map(|v| v.distance(x))
            .fold(f32::INFINITY, f32::min);
        assert!(nearest < 1e-5);
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let basis = BpsBasis::reference();
    assert!(matches!(
        encode_frames(&basis, &[], &[]),
        Err(BpsError::EmptyMesh)
    ));
    let mesh = vec![Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0)];
    assert!(matches!(
        encode_frames(&basis, &mesh, &[]),
        Err(BpsError::NonFiniteVertex { index: 1, .. })
    ));
    let mesh = vec![Vec3::ZERO, Vec3::X];
    let poses = [
        (Quat::IDENTITY, Vec3::ZERO),
        (Quat::from_xyzw(0.0, 0.0, 0.0, 0.0), Vec3::ZERO),
    ];
    assert!(matches!(
        encode_frames(&basis, &mesh, &poses),
        Err(BpsError::InvalidPose { frame: 1, .. })
    ));
    assert!(matches!(
        BpsBasis::from_points(vec![]),
        Err(BpsError::EmptyBasis)
    ));
    // Zero frames is not an error: nothing to encode.
    let empty = encode_frames(&basis, &mesh, &[]).expect("no frames");
    assert_eq!(empty.frame_count(), 0);
    assert!(empty.frame(0).is_none());
}
