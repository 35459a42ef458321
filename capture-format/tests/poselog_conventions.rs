//! Property tests for the conventions each format encodes: GL vs CV camera
//! axes, scalar-first vs scalar-last quaternions, row- vs column-major
//! matrices, time units, quaternion hemispheres and re-orthonormalisation.
//!
//! Files are written here from a random trajectory with matrix arithmetic
//! (not the parser's quaternion code) and must parse back to it.

use capture_format::clean::{RotationDefect, TimeUnit, detect_time_unit, orthonormalize};
use capture_format::{
    InputFiles, ParsedPoseLog, PoseLogError, PoseLogFormat, ZipLimits, parse_pose_log,
};
use glam::{DMat3, DQuat, DVec3};
use proptest::prelude::*;

fn rotation() -> impl Strategy<Value = DQuat> {
    prop::array::uniform4(-1.0f64..1.0)
        .prop_filter("non-degenerate", |v| {
            v.iter().map(|x| x * x).sum::<f64>() > 0.05
        })
        .prop_map(|v| DQuat::from_xyzw(v[0], v[1], v[2], v[3]).normalize())
}

fn translation() -> impl Strategy<Value = DVec3> {
    prop::array::uniform3(-5.0f64..5.0).prop_map(DVec3::from_array)
}

fn poses(n: usize) -> impl Strategy<Value = Vec<(DQuat, DVec3)>> {
    prop::collection::vec((rotation(), translation()), n)
}

fn parse(name: &str, text: String) -> Result<ParsedPoseLog, PoseLogError> {
    let input = InputFiles::from_bytes(name, text.into_bytes(), &ZipLimits::default())?;
    parse_pose_log(&input, None)
}

/// Row-major 3×3 of a rotation, built from the rotated basis vectors.
fn rows(q: DQuat) -> [[f64; 3]; 3] {
    let m = DMat3::from_quat(q);
    let c = [m.x_axis, m.y_axis, m.z_axis];
    [0, 1, 2].map(|r| [c[0][r], c[1][r], c[2][r]])
}

fn assert_same(parsed: &ParsedPoseLog, truth: &[(DQuat, DVec3)]) {
    assert_eq!(parsed.track.frames.len(), truth.len());
    for (frame, (q, t)) in parsed.track.frames.iter().zip(truth) {
        assert!(
            frame.pose.rotation.angle_between(*q) < 1e-6,
            "{:?} vs {q:?}",
            frame.pose.rotation
        );
        assert!((frame.pose.translation - *t).length() < 1e-6);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Stray stores R_cv = R_gl · diag(1, −1, −1) as a quaternion.
    #[test]
    fn stray_cv_quaternions_become_gl(truth in poses(6)) {
        let mut text = "timestamp, frame, x, y, z, qx, qy, qz, qw\n".to_string();
        for (i, (q, t)) in truth.iter().enumerate() {
            let cv = DMat3::from_quat(*q) * DMat3::from_diagonal(DVec3::new(1.0, -1.0, -1.0));
            let qc = DQuat::from_mat3(&cv);
            text += &format!("{}, {i}, {}, {}, {}, {}, {}, {}, {}\n",
                1000.0 + i as f64 / 60.0, t.x, t.y, t.z, qc.x, qc.y, qc.z, qc.w);
        }
        let parsed = parse("odometry.csv", text).unwrap();
        prop_assert_eq!(parsed.format, PoseLogFormat::StrayScanner);
        assert_same(&parsed, &truth);
    }

    /// ios_logger writes qw first; Record3D writes qw last.
    #[test]
    fn quaternion_orders(truth in poses(5)) {
        let mut ios = String::new();
        let mut r3d = Vec::new();
        for (i, (q, t)) in truth.iter().enumerate() {
            ios += &format!("{},{},{},{},{},{},{},{}\r\n",
                1.6e9 + i as f64 / 60.0, t.x, t.y, t.z, q.w, q.x, q.y, q.z);
            r3d.push(format!("[{},{},{},{},{},{},{}]", q.x, q.y, q.z, q.w, t.x, t.y, t.z));
        }
        let parsed = parse("ARposes.txt", ios).unwrap();
        prop_assert_eq!(parsed.format, PoseLogFormat::IosLogger);
        assert_same(&parsed, &truth);
        let json = format!(r#"{{"fps":30,"poses":[{}]}}"#, r3d.join(","));
        let parsed = parse("metadata.json", json).unwrap();
        prop_assert_eq!(parsed.format, PoseLogFormat::Record3d);
        assert_same(&parsed, &truth);
    }

    /// Row-major 3×4 (ARKit-Data-Logger) and 4×4 (3D Scanner App, native)
    /// parse; a transposed 4×4 is reported, not misread.
    #[test]
    fn row_and_column_major(truth in poses(4)) {
        let mut adl = "# Created at test\n".to_string();
        for (i, (q, t)) in truth.iter().enumerate() {
            let r = rows(*q);
            adl += &format!("{} {} {} {} {} {} {} {} {} {} {} {} {} \n",
                1_000_000_000_000u64 + i as u64 * 16_666_667,
                r[0][0], r[0][1], r[0][2], t.x, r[1][0], r[1][1], r[1][2], t.y,
                r[2][0], r[2][1], r[2][2], t.z);
        }
        let parsed = parse("ARKit_camera_pose.txt", adl).unwrap();
        prop_assert_eq!(parsed.format, PoseLogFormat::ArkitDataLogger);
        assert_same(&parsed, &truth);

        let matrix = |q: DQuat, t: DVec3, transposed: bool| {
            let r = rows(q);
            let mut m = [[r[0][0], r[0][1], r[0][2], t.x], [r[1][0], r[1][1], r[1][2], t.y],
                         [r[2][0], r[2][1], r[2][2], t.z], [0.0, 0.0, 0.0, 1.0]];
            if transposed {
                let c = m;
                for (a, row) in m.iter_mut().enumerate() {
                    for (b, v) in row.iter_mut().enumerate() {
                        *v = c[b][a];
                    }
                }
            }
            m.iter().flatten().map(|v| v.to_string()).collect::<Vec<_>>().join(",")
        };
        for transposed in [false, true] {
            let frames: Vec<String> = truth.iter().enumerate().map(|(i, (q, t))| {
                format!(r#"{{"timestamp":{},"transform":[{}]}}"#, i as f64 * 0.1, matrix(*q, *t, transposed))
            }).collect();
            let doc = format!(r#"{{"format":"omomo-pose-log","version":1,"kind":"camera","time_unit":"s","frames":[{}]}}"#, frames.join(","));
            let result = parse("log.json", doc);
            if transposed {
                let is_bad_rotation = matches!(result, Err(PoseLogError::BadRotation { .. }));
                prop_assert!(is_bad_rotation || truth[0].1.abs().max_element() < 1e-4);
            } else {
                assert_same(&result.unwrap(), &truth);
            }
        }
    }

    /// The unit that makes the median interval plausible is the true one.
    #[test]
    fn time_unit_detection(
        dt_s in (1.0 / 200.0)..1.5f64,
        origin_s in 0.0..2.0e6f64,
        unit in prop::sample::select(TimeUnit::ALL.to_vec()),
        jitter in prop::collection::vec(-0.05f64..0.05, 30),
    ) {
        let per_s = 1.0 / unit.seconds();
        let mut t = origin_s;
        let raw: Vec<f64> = jitter.iter().map(|j| { t += dt_s * (1.0 + j); t * per_s }).collect();
        prop_assert_eq!(detect_time_unit(&raw), Some(unit));
        // Through the native format without a time_unit key.
        let frames: Vec<String> = raw.iter().map(|ts| format!(
            r#"{{"timestamp":{ts},"position":[0,0,0],"orientation":[0,0,0.3826834,0.9238795]}}"#)).collect();
        let doc = format!(r#"{{"format":"omomo-pose-log","version":1,"kind":"object","frames":[{}]}}"#, frames.join(","));
        let parsed = parse("log.json", doc).unwrap();
        prop_assert_eq!(parsed.time_unit, unit);
        let last = parsed.track.frames.last().unwrap().time_s;
        let want = (raw[raw.len() - 1] - raw[0]) * unit.seconds();
        prop_assert!((last - want).abs() < 1e-6 * want.max(1.0));
    }

    /// q and −q are the same rotation: the track keeps one hemisphere.
    #[test]
    fn hemisphere_continuity(q in rotation(), steps in prop::collection::vec((-0.1f64..0.1, any::<bool>()), 8)) {
        let mut text = "timestamp, frame, x, y, z, qx, qy, qz, qw\n".to_string();
        let mut truth = Vec::new();
        let mut current = q;
        for (i, (angle, flip)) in steps.iter().enumerate() {
            current = (current * DQuat::from_rotation_y(*angle)).normalize();
            let written = if *flip { -current } else { current };
            text += &format!("{}, {i}, 0, 0, 0, {}, {}, {}, {}\n", 10.0 + i as f64 / 60.0,
                written.x, written.y, written.z, written.w);
            truth.push((current * DQuat::from_xyzw(1.0, 0.0, 0.0, 0.0), DVec3::ZERO));
        }
        let parsed = parse("odometry.csv", text).unwrap();
        assert_same(&parsed, &truth);
        for w in parsed.track.frames.windows(2) {
            prop_assert!(w[0].pose.rotation.dot(w[1].pose.rotation) > 0.0);
        }
    }

    /// Nearly orthonormal matrices are repaired to the nearest rotation;
    /// far-off ones and reflections are refused.
    #[test]
    fn orthonormalisation(q in rotation(), noise in prop::array::uniform9(-1.0f64..1.0), scale in 0.0..1e-3f64) {
        let truth = DMat3::from_quat(q);
        let noisy = truth + DMat3::from_cols_array(&noise.map(|v| v * scale));
        let fixed = orthonormalize(noisy).unwrap();
        let gram = fixed.transpose() * fixed - DMat3::IDENTITY;
        prop_assert!(gram.to_cols_array().iter().all(|v| v.abs() < 1e-12));
        prop_assert!((fixed.determinant() - 1.0).abs() < 1e-12);
        prop_assert!(DQuat::from_mat3(&fixed).angle_between(q) < 3.0 * scale + 1e-9);
        let far = truth * 1.1;
        let refused = matches!(orthonormalize(far), Err(RotationDefect::NotOrthonormal { .. }));
        prop_assert!(refused);
        let mirrored = truth * DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0));
        let reflection = matches!(orthonormalize(mirrored), Err(RotationDefect::Reflection { .. }));
        prop_assert!(reflection);
    }
}
