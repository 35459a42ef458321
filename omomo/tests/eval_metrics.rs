//! The evaluation metrics on cases small enough to compute by hand.

use glam::{Quat, Vec3};
use omomo::eval::collision::{ClosedMesh, PENETRATION_M, collision};
use omomo::eval::metrics::{
    Joints, contact_labels, contact_scores, dbscan_1d, floor_height, foot_sliding,
    foot_sliding_with_floor, hand_jpe_mm, hand_jpe_where_mm, mpjpe_mm, root_orientation,
    root_translation_mm,
};

/// A standing body: joints spread out, feet on the floor, ankles high
/// enough (20 cm) to stay out of the sliding measure.
fn still(frames: usize) -> Vec<Joints> {
    let mut j = [Vec3::ZERO; 24];
    for (k, p) in j.iter_mut().enumerate() {
        *p = Vec3::new(0.01 * k as f32, 0.0, 0.5 + 0.04 * k as f32);
    }
    j[7].z = 0.2;
    j[8].z = 0.2;
    j[10].z = 0.0;
    j[11].z = 0.0;
    vec![j; frames]
}

/// The unit cube [0, 1]³ as 12 outward triangles.
fn cube(offset: Vec3) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let v: Vec<Vec3> = (0..8)
        .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32) + offset)
        .collect();
    let f = vec![
        [0, 2, 1],
        [1, 2, 3], // z = 0, normal -z
        [4, 5, 6],
        [5, 7, 6], // z = 1
        [0, 1, 4],
        [1, 5, 4], // y = 0
        [2, 6, 3],
        [3, 6, 7], // y = 1
        [0, 4, 2],
        [2, 4, 6], // x = 0
        [1, 3, 5],
        [3, 7, 5], // x = 1
    ];
    (v, f)
}

#[test]
fn hand_jpe_is_the_mean_palm_distance_in_mm() {
    let gt = still(4);
    let mut pred = gt.clone();
    for f in &mut pred {
        f[22] += Vec3::new(0.03, 0.04, 0.0); // 50 mm
        f[23] += Vec3::new(0.0, 0.0, 0.01); // 10 mm
    }
    assert!((hand_jpe_mm(&pred, &gt) - 30.0).abs() < 1e-3);
}

#[test]
fn hand_jpe_where_counts_only_the_chosen_frames() {
    let gt = still(4);
    let mut pred = gt.clone();
    for (t, f) in pred.iter_mut().enumerate() {
        // 20 mm off in the first two frames, 60 mm in the last two.
        let off = if t < 2 { 0.02 } else { 0.06 };
        f[22].x += off;
        f[23].y += off;
    }
    let first = [true, true, false, false];
    let rest: Vec<bool> = first.iter().map(|k| !k).collect();
    assert!((hand_jpe_where_mm(&pred, &gt, &first) - 20.0).abs() < 1e-3);
    assert!((hand_jpe_where_mm(&pred, &gt, &rest) - 60.0).abs() < 1e-3);
    assert!((hand_jpe_mm(&pred, &gt) - 40.0).abs() < 1e-3);
    // No frame chosen: nothing to average.
    assert_eq!(hand_jpe_where_mm(&pred, &gt, &[false; 4]), 0.0);
}

#[test]
fn mpjpe_ignores_global_translation_and_counts_all_24_joints() {
    let gt = still(3);
    let shifted: Vec<Joints> = gt
        .iter()
        .map(|f| f.map(|p| p + Vec3::new(1.0, -2.0, 0.3)))
        .collect();
    assert!(mpjpe_mm(&shifted, &gt) < 1e-3);
    assert!(
        (root_translation_mm(&shifted, &gt) - 1000.0 * Vec3::new(1.0, -2.0, 0.3).length()).abs()
            < 0.1
    );
    let mut one = gt.clone();
    for f in &mut one {
        f[5].x += 0.024; // 24 mm on one of 24 joints
    }
    assert!((mpjpe_mm(&one, &gt) - 1.0).abs() < 1e-3);
}

#[test]
fn root_orientation_is_the_frobenius_distance_to_identity() {
    let id = vec![Quat::IDENTITY; 2];
    assert!(root_orientation(&id, &id) < 1e-6);
    let half = vec![Quat::from_rotation_z(std::f32::consts::PI); 2];
    assert!((root_orientation(&half, &id) - 8f32.sqrt()).abs() < 1e-5);
    let quarter = vec![Quat::from_rotation_x(std::f32::consts::FRAC_PI_2); 2];
    assert!((root_orientation(&quarter, &id) - 2.0).abs() < 1e-5);
}

#[test]
fn contact_scores_follow_the_reference_conventions() {
    let gt = [true, true, false, false, true];
    let pred = [true, false, true, false, true];
    let s = contact_scores(&pred, &gt);
    assert!((s.precision - 2.0 / 3.0).abs() < 1e-6);
    assert!((s.recall - 2.0 / 3.0).abs() < 1e-6);
    assert!((s.f1 - 2.0 / 3.0).abs() < 1e-6);
    assert!((s.accuracy - 0.6).abs() < 1e-6);
    // Nothing predicted: precision 0; nothing true: recall 0; F1 0.
    let none = contact_scores(&[false; 3], &[false; 3]);
    assert_eq!(
        (none.precision, none.recall, none.f1, none.accuracy),
        (0.0, 0.0, 0.0, 1.0)
    );
    // Labels: a palm 4 cm from a vertex is in contact, 6 cm is not.
    let mut j = still(2);
    j[0][22] = Vec3::new(0.04, 0.0, 0.0);
    j[1][22] = Vec3::new(0.06, 0.0, 0.0);
    j[1][23] = Vec3::new(0.0, 0.0, 0.07);
    let verts = vec![vec![Vec3::ZERO]; 2];
    assert_eq!(contact_labels(&j, &verts, 0.05), vec![true, false]);
}

#[test]
fn dbscan_finds_dense_groups_and_noise() {
    let values = [0.0, 0.001, 0.002, 0.1, 0.101, 0.102, 0.103, 0.5];
    let labels = dbscan_1d(&values, 0.005, 3);
    assert_eq!(labels, vec![0, 0, 0, 1, 1, 1, 1, -1]);
}

#[test]
fn floor_is_the_lowest_static_toe_cluster() {
    // Toes resting at z = 0.03 for the whole sequence.
    let mut j = still(30);
    for f in &mut j {
        f[10].z = 0.03;
        f[11].z = 0.03;
    }
    assert!((floor_height(&j) - 0.03).abs() < 1e-6);
    // Moving toes are never static: floor 0.
    for (t, f) in j.iter_mut().enumerate() {
        f[10].x = 0.02 * t as f32;
        f[11].x = 0.02 * t as f32;
    }
    assert_eq!(floor_height(&j), 0.0);
}

#[test]
fn foot_sliding_of_a_sliding_toe_matches_the_formula() {
    // Toe 10 slides 1 cm per frame on the floor; everything else is still.
    let frames = 31;
    let mut j = still(frames);
    for (t, f) in j.iter_mut().enumerate() {
        f[10].x += 0.01 * t as f32;
    }
    // Floor from the resting right toe: 0. Per pair: 0.01 · (2 − 2⁰) = 0.01.
    let expected = (frames - 1) as f32 * 0.01 / frames as f32 * 1000.0 / 4.0;
    assert!(
        (foot_sliding(&j) - expected).abs() < 1e-3,
        "{} vs {expected}",
        foot_sliding(&j)
    );
    // At half the threshold height the weight is 2 − √2.
    let lifted: Vec<Joints> = j
        .iter()
        .map(|f| {
            let mut f = *f;
            f[10].z = 0.02;
            f
        })
        .collect();
    let weighted = expected * (2.0 - 2f32.sqrt());
    assert!((foot_sliding_with_floor(&lifted, 0.0) - weighted).abs() < 1e-3);
    // Above H (4 cm for toes) nothing counts.
    let high: Vec<Joints> = j.iter().map(|f| f.map(|p| p + Vec3::Z)).collect();
    assert!(foot_sliding_with_floor(&high, 0.0) < 1e-6);
}

#[test]
fn winding_number_and_signed_distance_of_a_closed_box() {
    let (v, f) = cube(Vec3::ZERO);
    let mesh = ClosedMesh::new(v, f);
    assert!((mesh.winding_number(Vec3::splat(0.5)) - 1.0).abs() < 1e-4);
    assert!(mesh.winding_number(Vec3::new(2.0, 0.5, 0.5)).abs() < 1e-4);
    assert!(mesh.contains(Vec3::new(0.9, 0.2, 0.3)));
    assert!(!mesh.contains(Vec3::new(1.1, 0.2, 0.3)));
    assert!((mesh.signed_distance(Vec3::new(0.5, 0.5, 0.1)) + 0.1).abs() < 1e-5);
    assert!((mesh.signed_distance(Vec3::new(0.5, 0.5, 1.25)) - 0.25).abs() < 1e-5);
    // Two overlapping closed parts: winding 2 in the overlap, still inside.
    let (mut v2, mut f2) = cube(Vec3::ZERO);
    let (v3, f3) = cube(Vec3::new(0.5, 0.0, 0.0));
    f2.extend(f3.iter().map(|t| t.map(|i| i + 8)));
    v2.extend(v3);
    let union = ClosedMesh::new(v2, f2);
    assert!((union.winding_number(Vec3::new(0.75, 0.5, 0.5)) - 2.0).abs() < 1e-4);
    assert!(union.contains(Vec3::new(1.4, 0.5, 0.5)));
}

#[test]
fn collision_counts_frames_with_a_point_deeper_than_4_cm() {
    let (v, f) = cube(Vec3::ZERO);
    let mesh = ClosedMesh::new(v, f);
    // Frame 0: a point 10 cm deep; frame 1: 2 cm deep (below threshold);
    // frame 2: outside; frame 3: the object moved onto the point.
    let points = vec![
        vec![Vec3::new(0.5, 0.5, 0.9)],
        vec![Vec3::new(0.5, 0.5, 0.98)],
        vec![Vec3::new(3.0, 0.5, 0.5)],
        vec![Vec3::new(3.5, 0.5, 0.5)],
    ];
    let poses = vec![
        (Quat::IDENTITY, Vec3::ZERO),
        (Quat::IDENTITY, Vec3::ZERO),
        (Quat::IDENTITY, Vec3::ZERO),
        (Quat::IDENTITY, Vec3::new(3.0, 0.0, 0.0)),
    ];
    let c = collision(&points, &mesh, &poses);
    assert!((c.percent - 50.0).abs() < 1e-4, "{c:?}");
    assert!((c.depth_m - 0.3).abs() < 1e-4, "{c:?}"); // mean of 0.1 and 0.5
    assert_eq!(PENETRATION_M, 0.04);
}
