//! Window plans over long captures, known-prefix conditioning rows and
//! cross-faded stitching.

use glam::{Quat, Vec3};
use motion_format::rotation::quat_from_rotation_6d;
use motion_format::{JOINT_COUNT, ROTATED_JOINT_COUNT};
use omomo::canon::CanonFrame;
use omomo::normalize::JointStats;
use omomo::windows::{
    BODY_DIM, KnownPrefix, WindowError, WindowPlan, body_rows, hand_rows, stitch, stitch_positions,
    stitch_rotations,
};
use proptest::prelude::*;

proptest! {
    #[test]
    fn plans_cover_the_sequence_with_full_overlapping_windows(
        total in 30usize..3000, window in 30usize..200, overlap_frac in 0.0f32..0.9,
    ) {
        let overlap = ((window as f32) * overlap_frac) as usize;
        let plan = WindowPlan::new(total, window, overlap).expect("plan");
        let w = &plan.windows;
        prop_assert_eq!(w[0].start, 0);
        prop_assert_eq!(w[w.len() - 1].end, total);
        if total <= window {
            prop_assert_eq!(w.len(), 1);
            prop_assert_eq!(plan.padding(0), window - total);
        } else {
            for (k, range) in w.iter().enumerate() {
                prop_assert_eq!(range.len(), window);
                prop_assert_eq!(plan.padding(k), 0);
            }
            for pair in w.windows(2) {
                prop_assert!(pair[1].start > pair[0].start);
                prop_assert!(pair[0].end - pair[1].start >= overlap, "{:?}", pair);
            }
            // No more windows than needed: all but the last advance by the stride.
            for pair in w[..w.len() - 1].windows(2) {
                prop_assert_eq!(pair[1].start - pair[0].start, window - overlap);
            }
        }
        for k in 1..w.len() {
            let known = plan.known_range(k);
            prop_assert_eq!(known.start, w[k].start);
            prop_assert_eq!(known.end, w[k - 1].end);
        }
    }
}

#[test]
fn default_plan_examples() {
    let plan = WindowPlan::with_defaults(300).expect("plan");
    assert_eq!(plan.windows, vec![0..120, 90..210, 180..300]);
    let plan = WindowPlan::with_defaults(250).expect("plan");
    assert_eq!(plan.windows, vec![0..120, 90..210, 130..250]);
    assert_eq!(plan.known_range(2), 130..210);
    let short = WindowPlan::with_defaults(45).expect("plan");
    assert_eq!(short.windows, vec![0..45]);
    assert_eq!(short.padding(0), 75);
    assert!(matches!(
        WindowPlan::with_defaults(29),
        Err(WindowError::TooShort {
            frames: 29,
            min: 30
        })
    ));
    assert!(matches!(
        WindowPlan::new(500, 120, 120),
        Err(WindowError::BadShape { .. })
    ));
}

#[test]
fn known_prefix_masks_the_leading_rows() {
    let rows: Vec<f32> = (0..12).map(|i| i as f32 + 1.0).collect();
    let known = KnownPrefix::from_rows(&rows, 6, 5).expect("prefix");
    assert_eq!(known.known_frames, 2);
    assert_eq!(known.values.len(), 30);
    assert_eq!(&known.values[..12], &rows[..]);
    assert!(known.values[12..].iter().all(|v| *v == 0.0));
    assert!(known.mask[..12].iter().all(|m| *m == 1.0));
    assert!(known.mask[12..].iter().all(|m| *m == 0.0));
    assert!(KnownPrefix::from_rows(&rows, 5, 5).is_err());
    assert!(
        KnownPrefix::from_rows(&rows, 2, 5).is_err(),
        "6 rows do not fit 5 frames"
    );
}

fn stats() -> JointStats {
    let lo = [Vec3::new(-1.0, -1.5, 0.0); JOINT_COUNT];
    let hi = [Vec3::new(1.0, 0.5, 2.0); JOINT_COUNT];
    JointStats::from_windows([&[lo, hi][..]]).expect("stats")
}

#[test]
fn conditioning_rows_are_in_the_new_windows_canonical_frame() {
    let stats = stats();
    let frame = CanonFrame::from_root(Vec3::new(3.0, -2.0, 0.9), Quat::from_rotation_z(0.7));
    let to_c = frame.to_canonical();
    let left = vec![Vec3::new(3.2, -1.9, 1.0), Vec3::new(3.3, -1.8, 1.1)];
    let right = vec![Vec3::new(2.9, -2.3, 1.05), Vec3::new(2.8, -2.2, 1.0)];
    let rows = hand_rows(&left, &right, &frame, &stats).expect("rows");
    assert_eq!(rows.len(), 12);
    let (l, r) = stats.denormalize_hands(&rows[6..12].try_into().expect("6"));
    assert!((l - to_c.point(left[1])).length() < 1e-5);
    assert!((r - to_c.point(right[1])).length() < 1e-5);
    // Back in the world, they are the palms we started from.
    assert!((frame.to_world().point(l) - left[1]).length() < 1e-5);

    let joints = vec![[Vec3::new(3.0, -2.0, 1.0); JOINT_COUNT]; 3];
    let q = Quat::from_rotation_y(0.3);
    let rots = vec![[q; ROTATED_JOINT_COUNT]; 3];
    let body = body_rows(&joints, &rots, &frame, &stats).expect("rows");
    assert_eq!(body.len(), 3 * BODY_DIM);
    let root = stats.denormalize(&body[..72].try_into().expect("72"))[0];
    assert!((root - to_c.point(joints[0][0])).length() < 1e-5);
    let r0 = quat_from_rotation_6d(body[72..78].try_into().expect("6")).expect("rotation");
    assert!(r0.dot(to_c.rotation(q)).abs() > 1.0 - 1e-5);
    assert!(matches!(
        hand_rows(&left, &right[..1], &frame, &stats),
        Err(WindowError::LengthMismatch {
            first: 2,
            second: 1
        })
    ));
}

const TOTAL: usize = 210;

fn clip_position(t: usize) -> Vec3 {
    let t = t as f32;
    Vec3::new(
        0.3 * (0.05 * t).sin(),
        0.01 * t,
        1.0 + 0.1 * (0.08 * t).cos(),
    )
}

fn clip_rotation(t: usize) -> Quat {
    let t = t as f32;
    Quat::from_rotation_z(0.017 * t) * Quat::from_rotation_x(0.2 * (0.06 * t).sin())
}

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

#[test]
fn stitching_two_disagreeing_windows_adds_no_jump() {
    let plan = WindowPlan::with_defaults(TOTAL).expect("plan");
    assert_eq!(plan.windows, vec![0..120, 90..210]);
    let offset = Vec3::new(0.05, -0.03, 0.02);
    let truth: Vec<[Vec3; 2]> = (0..TOTAL)
        .map(|t| [clip_position(t), clip_position(t) * 0.5])
        .collect();
    let window = |k: usize, shift: Vec3| -> Vec<[Vec3; 2]> {
        plan.windows[k]
            .clone()
            .map(|t| [truth[t][0] + shift, truth[t][1] + shift])
            .collect()
    };
    let outputs = vec![window(0, Vec3::ZERO), window(1, offset)];
    let stitched = stitch_positions(&plan, &outputs).expect("stitch");
    assert_eq!(stitched.len(), TOTAL);
    // Outside the overlap, each window is taken as it is.
    assert_eq!(stitched[..90], truth[..90]);
    assert_eq!(stitched[120..], outputs[1][30..]);

    let steps = |seq: &[[Vec3; 2]]| -> Vec<f32> {
        (1..seq.len())
            .map(|t| seq[t][0].distance(seq[t - 1][0]))
            .collect()
    };
    let clip_steps = steps(&truth);
    let normal = median(clip_steps.clone());
    let excess = |seq: &[[Vec3; 2]]| -> f32 {
        steps(seq)
            .iter()
            .zip(&clip_steps)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max)
    };
    let stitched_excess = excess(&stitched);
    assert!(
        stitched_excess <= normal,
        "stitching adds {stitched_excess} m a frame, the clip moves {normal} m"
    );
    assert!(
        steps(&stitched)
            .iter()
            .all(|s| *s <= clip_steps.iter().copied().fold(0.0, f32::max) + 0.5 * normal)
    );
    // A hard cut at the start of the second window would jump by the offset.
    let mut cut = truth[..90].to_vec();
    cut.extend_from_slice(&outputs[1]);
    assert!(excess(&cut) > 2.0 * normal);
}

#[test]
fn stitching_rotations_slerps_without_jumps() {
    let plan = WindowPlan::with_defaults(TOTAL).expect("plan");
    let truth: Vec<[Quat; 1]> = (0..TOTAL).map(|t| [clip_rotation(t)]).collect();
    let offset = Quat::from_axis_angle(Vec3::new(1.0, 1.0, 0.0).normalize(), 0.15);
    let outputs = vec![
        truth[..120].to_vec(),
        // The second window disagrees by a constant rotation, and stores it
        // with the opposite sign (q and -q are the same rotation).
        truth[90..].iter().map(|q| [-(offset * q[0])]).collect(),
    ];
    let stitched = stitch_rotations(&plan, &outputs).expect("stitch");
    let steps = |seq: &[[Quat; 1]]| -> Vec<f32> {
        (1..seq.len())
            .map(|t| seq[t][0].angle_between(seq[t - 1][0]))
            .collect()
    };
    let clip_steps = steps(&truth);
    let normal = median(clip_steps.clone());
    let worst = steps(&stitched)
        .iter()
        .zip(&clip_steps)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(
        worst <= normal,
        "stitching adds {worst} rad a frame, the clip turns {normal}"
    );
    // After the overlap the second window is taken as it is.
    assert!(stitched[200][0].dot(offset * truth[200][0]).abs() > 1.0 - 1e-6);
}

#[test]
fn stitching_checks_the_outputs_against_the_plan() {
    let plan = WindowPlan::with_defaults(TOTAL).expect("plan");
    let lerp = |a: &f32, b: &f32, w: f32| a + (b - a) * w;
    assert!(matches!(
        stitch(&plan, &[vec![0.0f32; 120]], lerp),
        Err(WindowError::WindowCount {
            found: 1,
            expected: 2
        })
    ));
    assert!(matches!(
        stitch(&plan, &[vec![0.0f32; 120], vec![0.0; 119]], lerp),
        Err(WindowError::WindowLength {
            index: 1,
            found: 119,
            expected: 120
        })
    ));
    // Three windows over one frame (the end-aligned last window) still blend
    // into a continuous sequence of constants 0 → 1 → 2.
    let plan = WindowPlan::with_defaults(250).expect("plan");
    let outputs: Vec<Vec<f32>> = (0..3).map(|k| vec![k as f32; 120]).collect();
    let s = stitch(&plan, &outputs, lerp).expect("stitch");
    assert_eq!(s.len(), 250);
    assert!(
        s.windows(2)
            .all(|p| (p[1] - p[0]).abs() < 0.1 && p[1] >= p[0])
    );
    assert_eq!((s[0], s[249]), (0.0, 2.0));
}
