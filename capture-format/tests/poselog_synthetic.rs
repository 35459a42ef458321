//! Synthetic exports for the formats without public samples (written by
//! `tools/gen_poselog_fixtures.py` with scipy as the reference for the
//! conventions) parse back to the known trajectory within 1e-5 m / 1e-5 rad.

use std::path::Path;

use capture_format::poselog::{CameraAxes, ParseOptions, PoseKind};
use capture_format::{
    InputFiles, ParsedPoseLog, SourceWorld, ZipLimits, parse_pose_log, parse_pose_log_with,
};
use glam::{DQuat, DVec3};
use serde_json::Value;

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/poselog");

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn check(name: &str) -> ParsedPoseLog {
    let dir = Path::new(FIXTURES).join(name);
    let expected: Value =
        serde_json::from_slice(&std::fs::read(dir.join("expected.json")).unwrap()).unwrap();
    let input = InputFiles::from_path(&dir.join("export"), &ZipLimits::default()).unwrap();
    let parsed = parse_pose_log(&input, None).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(parsed.format.name(), expected["format"], "{name}");
    assert_eq!(parsed.source_file, expected["source_file"], "{name}");
    let origin = expected["time_origin_s"].as_f64().unwrap();
    assert!((parsed.track.time_origin_s - origin).abs() < 1e-6, "{name}");
    let frames = expected["frames"].as_array().unwrap();
    assert_eq!(parsed.track.frames.len(), frames.len(), "{name}");
    assert_eq!(parsed.frames_kept, frames.len());
    for (i, (got, want)) in parsed.track.frames.iter().zip(frames).enumerate() {
        let t = want["t"].as_f64().unwrap();
        assert!(
            (got.time_s - t).abs() < 1e-6,
            "{name} frame {i}: t {} vs {t}",
            got.time_s
        );
        let p = vec_of(&want["p"]);
        let err_m = (got.pose.translation - DVec3::new(p[0], p[1], p[2])).length();
        assert!(err_m < 1e-5, "{name} frame {i}: position off by {err_m} m");
        let q = vec_of(&want["q"]);
        let want_q = DQuat::from_xyzw(q[0], q[1], q[2], q[3]).normalize();
        let err_rad = got.pose.rotation.angle_between(want_q);
        assert!(
            err_rad < 1e-5,
            "{name} frame {i}: rotation off by {err_rad} rad"
        );
        if let Some(k) = want.get("k") {
            let k = vec_of(k);
            let got_k = got
                .intrinsics
                .unwrap_or_else(|| panic!("{name} frame {i}: no intrinsics"));
            let got_k = [got_k.fx, got_k.fy, got_k.cx, got_k.cy];
            for (a, b) in got_k.iter().zip(&k) {
                assert!(
                    (a - b).abs() < 1e-6,
                    "{name} frame {i}: intrinsics {got_k:?} vs {k:?}"
                );
            }
        }
    }
    assert!(
        parsed
            .track
            .frames
            .windows(2)
            .all(|w| w[0].pose.rotation.dot(w[1].pose.rotation) > 0.0),
        "{name}: quaternions must share a hemisphere"
    );
    assert_eq!(
        parsed.gaps.len() as u64,
        expected["gaps"].as_u64().unwrap(),
        "{name}"
    );
    assert_eq!(parsed.segments.len(), parsed.gaps.len() + 1);
    let dropped: Vec<(String, u64)> = parsed
        .dropped
        .iter()
        .map(|d| (format!("{:?}", d.reason), d.count as u64))
        .collect();
    let mut want_dropped: Vec<(String, u64)> = expected
        .get("dropped")
        .and_then(Value::as_object)
        .map(|m| {
            m.iter()
                .map(|(k, v)| (k.clone(), v.as_u64().unwrap()))
                .collect()
        })
        .unwrap_or_default();
    let mut got_dropped = dropped.clone();
    got_dropped.sort();
    want_dropped.sort();
    assert_eq!(got_dropped, want_dropped, "{name}");
    let loss = expected
        .get("tracking_loss")
        .and_then(Value::as_u64)
        .unwrap_or(0);
    assert_eq!(parsed.tracking_loss.len() as u64, loss, "{name}");
    let world = match expected.get("world").and_then(Value::as_str) {
        Some("zup") => SourceWorld::ZUp,
        Some("first-camera") => SourceWorld::FirstCamera,
        _ => SourceWorld::ArkitGravity,
    };
    assert_eq!(parsed.track.world, world, "{name}");
    let kind = match expected.get("kind").and_then(Value::as_str) {
        Some("object") => PoseKind::Object,
        _ => PoseKind::Camera,
    };
    assert_eq!(parsed.kind, kind, "{name}");
    if let Some(floors) = expected.get("floor_heights") {
        assert_eq!(parsed.floor_heights, vec_of(floors), "{name}");
    }
    for needle in expected
        .get("warnings_contain")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
    {
        let needle = needle.as_str().unwrap();
        assert!(
            parsed.warnings.iter().any(|w| w.contains(needle)),
            "{name}: no warning containing {needle:?} in {:?}",
            parsed.warnings
        );
    }
    for needle in expected
        .get("conventions_contain")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
    {
        let needle = needle.as_str().unwrap();
        assert!(
            parsed.conventions.contains(needle),
            "{name}: conventions {:?} do not contain {needle:?}",
            parsed.conventions
        );
    }
    parsed
}

/// Parses a fixture's export with explicit options.
fn parse_fixture(name: &str, camera_axes: Option<CameraAxes>) -> ParsedPoseLog {
    let dir = Path::new(FIXTURES).join(name).join("export");
    let input = InputFiles::from_path(&dir, &ZipLimits::default()).unwrap();
    parse_pose_log_with(
        &input,
        &ParseOptions {
            format: None,
            camera_axes,
        },
    )
    .unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Largest errors of a parsed track against a fixture's truth: camera
/// position (m), rotation (rad), and the position of a point 0.5 m in front
/// of the camera (m), which is where a held object sits.
fn max_errors(name: &str, parsed: &ParsedPoseLog) -> (f64, f64, f64) {
    let path = Path::new(FIXTURES).join(name).join("expected.json");
    let expected: Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    let frames = expected["frames"].as_array().unwrap();
    assert_eq!(parsed.track.frames.len(), frames.len(), "{name}");
    let ahead = DVec3::new(0.0, 0.0, -0.5);
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    for (got, want) in parsed.track.frames.iter().zip(frames) {
        let p = vec_of(&want["p"]);
        let p = DVec3::new(p[0], p[1], p[2]);
        let q = vec_of(&want["q"]);
        let q = DQuat::from_xyzw(q[0], q[1], q[2], q[3]).normalize();
        let object = (got.pose.translation + got.pose.rotation * ahead - (p + q * ahead)).length();
        worst.0 = worst.0.max((got.pose.translation - p).length());
        worst.1 = worst.1.max(got.pose.rotation.angle_between(q));
        worst.2 = worst.2.max(object);
    }
    worst
}

#[test]
fn native_json_camera_with_tracking_states() {
    let parsed = check("native_camera");
    assert_eq!(parsed.rows_read, 90);
    let (start, end) = parsed.tracking_loss[0];
    assert!((start - 40.0 / 60.0).abs() < 1e-6 && (end - 41.0 / 60.0).abs() < 1e-6);
    assert_eq!(
        parsed.track.frames[0].intrinsics.unwrap().size,
        Some((1920, 1440))
    );
}

#[test]
fn native_json_lines_object_track() {
    let parsed = check("native_object_jsonl");
    assert_eq!(parsed.up_hint, Some(DVec3::Z));
    assert!((parsed.native_rate_hz - 30.0).abs() < 1e-6);
}

#[test]
fn native_cv_axes_and_inferred_nanoseconds() {
    let parsed = check("native_cv_ns");
    assert_eq!(
        parsed.time_unit,
        capture_format::poselog::TimeUnit::Nanoseconds
    );
}

#[test]
fn stray_seven_columns_without_header_or_timestamps() {
    let parsed = check("stray7");
    assert!((parsed.native_rate_hz - 60.0).abs() < 1e-9);
}

#[test]
fn stray_seven_columns_cv_is_detected_as_cv() {
    let parsed = check("stray7");
    assert!(!parsed.warnings.iter().any(|w| w.contains("camera axes")));
    let (m, rad, object) = max_errors("stray7", &parsed);
    assert!(
        m < 1e-6 && rad < 1e-6 && object < 1e-6,
        "{m} {rad} {object}"
    );
}

#[test]
fn stray_seven_columns_gl_landscape_is_detected() {
    let parsed = check("stray7_gl");
    let (m, rad, object) = max_errors("stray7_gl", &parsed);
    assert!(
        m < 1e-6 && rad < 1e-6 && object < 1e-6,
        "{m} {rad} {object}"
    );
    // The decision replaces the generic image-down warning.
    assert!(
        !parsed
            .warnings
            .iter()
            .any(|w| w.contains("image-down axis points"))
    );
}

#[test]
fn stray_seven_columns_gl_portrait_is_detected_from_the_view_direction() {
    let parsed = check("stray7_gl_portrait");
    let (m, rad, object) = max_errors("stray7_gl_portrait", &parsed);
    assert!(
        m < 1e-6 && rad < 1e-6 && object < 1e-6,
        "{m} {rad} {object}"
    );
    assert!(
        parsed
            .conventions
            .contains("image-down near horizontal (portrait)"),
        "{}",
        parsed.conventions
    );
}

#[test]
fn stray_seven_columns_override_forces_the_other_reading() {
    // A GL file forced to CV is the old behaviour: 180° about camera x.
    let forced = parse_fixture("stray7_gl", Some(CameraAxes::Cv));
    assert!(forced.conventions.contains("caller override"));
    assert!(!forced.warnings.iter().any(|w| w.contains("read as GL")));
    let (m, rad, object) = max_errors("stray7_gl", &forced);
    assert!(m < 1e-6, "positions are raw in both readings: {m}");
    assert!((rad - std::f64::consts::PI).abs() < 1e-6, "{rad}");
    // The point 0.5 m ahead lands 0.5 m behind the camera instead.
    assert!((object - 1.0).abs() < 1e-6, "{object}");
    // A CV file forced to GL.
    let forced = parse_fixture("stray7", Some(CameraAxes::Gl));
    assert!(
        forced
            .conventions
            .contains("taken as GL camera axes (caller override)"),
        "{}",
        forced.conventions
    );
    let (_, rad, _) = max_errors("stray7", &forced);
    assert!((rad - std::f64::consts::PI).abs() < 1e-6, "{rad}");
    // Forcing the reading the data would pick changes nothing but the words.
    let same = parse_fixture("stray7_gl", Some(CameraAxes::Gl));
    let (m, rad, _) = max_errors("stray7_gl", &same);
    assert!(m < 1e-6 && rad < 1e-6);
}

/// A portrait hold looking level has no vertical camera y or z axis: the
/// data cannot tell the conventions apart, so the documented CV reading is
/// kept and the report says why.
#[test]
fn stray_seven_columns_ambiguous_keeps_cv_with_a_warning() {
    let mut text = String::new();
    for i in 0..60 {
        let yaw = i as f64 * 0.01;
        // Upright portrait (camera x down), level view; CV file rotation.
        let gl = DQuat::from_rotation_y(yaw) * DQuat::from_rotation_z(-std::f64::consts::FRAC_PI_2);
        let q = gl * DQuat::from_xyzw(1.0, 0.0, 0.0, 0.0);
        text += &format!(
            "{}, 1.2, 0.3, {}, {}, {}, {}\n",
            i as f64 * 0.01,
            q.x,
            q.y,
            q.z,
            q.w
        );
    }
    let input =
        InputFiles::from_bytes("odometry.csv", text.into_bytes(), &ZipLimits::default()).unwrap();
    let parsed = parse_pose_log(&input, None).unwrap();
    assert!(
        parsed
            .conventions
            .contains("documented reading: the data did not decide"),
        "{}",
        parsed.conventions
    );
    let warning = parsed
        .warnings
        .iter()
        .find(|w| w.contains("do not tell GL from CV"))
        .unwrap_or_else(|| panic!("{:?}", parsed.warnings));
    assert!(warning.contains("100% too close to level"), "{warning}");
    for (i, frame) in parsed.track.frames.iter().enumerate() {
        let q = DQuat::from_rotation_y(i as f64 * 0.01)
            * DQuat::from_rotation_z(-std::f64::consts::FRAC_PI_2);
        assert!(frame.pose.rotation.angle_between(q) < 1e-6);
    }
}

/// 9- and 15-column files keep the documented CV reading even when their
/// data look like GL: only the 7-column layout is decided from the data.
#[test]
fn stray_nine_columns_are_not_decided_from_the_data() {
    let dir = Path::new(FIXTURES).join("stray7_gl/export/odometry.csv");
    let seven = std::fs::read_to_string(dir).unwrap();
    let mut text = "timestamp, frame, x, y, z, qx, qy, qz, qw\n".to_string();
    for (i, line) in seven.lines().enumerate() {
        text += &format!("{}, {i:06}, {line}\n", 100.0 + i as f64 / 60.0);
    }
    let input =
        InputFiles::from_bytes("odometry.csv", text.into_bytes(), &ZipLimits::default()).unwrap();
    let parsed = parse_pose_log(&input, None).unwrap();
    assert!(
        parsed
            .conventions
            .contains("in CV camera axes converted to GL, ")
    );
    assert!(!parsed.conventions.contains("7-column"));
    assert!(
        parsed
            .warnings
            .iter()
            .any(|w| w.contains("image-down axis points"))
    );
    let (_, rad, _) = max_errors("stray7_gl", &parsed);
    assert!((rad - std::f64::consts::PI).abs() < 1e-6, "{rad}");
}

#[test]
fn stray_nine_columns_with_crlf_duplicates_and_camera_matrix() {
    let parsed = check("stray9");
    assert_eq!(parsed.rows_read, 92);
}

#[test]
fn record3d_new_key_set() {
    let parsed = check("record3d_new");
    assert_eq!(parsed.up_hint, None);
    assert_eq!(
        parsed.track.frames[0].intrinsics.unwrap().size,
        Some((720, 960))
    );
}

#[test]
fn polycam_prefers_corrected_cameras_and_sorts_numerically() {
    let parsed = check("polycam_corrected");
    assert!(parsed.conventions.contains("loop-closed"));
}

#[test]
fn nerfstudio_without_timestamps() {
    let parsed = check("nerfstudio");
    assert!((parsed.native_rate_hz - 30.0).abs() < 1e-9);
}

#[test]
fn nerfcapture_frames_sorted_by_timestamp() {
    check("nerfcapture");
}

#[test]
fn three_d_scanner_app_frame_files() {
    let parsed = check("scanner3d");
    assert_eq!(parsed.rows_read, 36);
}
