//! Every real ARKit export in `shared/data/arkit-samples/` is detected and
//! parsed; frame counts, durations, rates and gaps are recomputed here from
//! the files themselves, and the poses pass a physical check (how the phone
//! was held relative to gravity).
//!
//! Skips quietly when the samples are absent, unless `OMOMO_SHARED_DATA` is
//! set, in which case a missing file fails loudly.

use std::path::{Path, PathBuf};

use capture_format::poselog::CameraAxes;
use capture_format::{
    InputFiles, ParseOptions, ParsedPoseLog, PoseLogError, PoseLogFormat, SourceWorld, ZipLimits,
    detect_format, parse_pose_log, parse_pose_log_with,
};
use glam::DVec3;

const SAMPLES: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../shared/data/arkit-samples"
);

fn sample(rel: &str) -> Option<PathBuf> {
    let path = Path::new(SAMPLES).join(rel);
    if path.exists() {
        return Some(path);
    }
    if std::env::var_os("OMOMO_SHARED_DATA").is_some() {
        panic!("sample missing: {}", path.display());
    }
    None
}

fn load(rel: &str) -> Option<(InputFiles, ParsedPoseLog)> {
    let path = sample(rel)?;
    let input = InputFiles::from_path(&path, &ZipLimits::default()).unwrap();
    let parsed = parse_pose_log(&input, None).unwrap_or_else(|e| panic!("{rel}: {e}"));
    Some((input, parsed))
}

/// Data lines of a text file, split into fields, parsed independently of
/// the crate: `#` comments, blank lines and a header line are skipped.
fn table(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#') && !l.starts_with("timestamp"))
        .map(|l| {
            l.split([',', ' '])
                .filter(|f| !f.trim().is_empty())
                .map(|f| f.trim().parse::<f64>().unwrap())
                .collect()
        })
        .collect()
}

/// Median interval, duration and number of intervals above 1.5 × median.
fn timing(times_s: &[f64]) -> (f64, f64, usize) {
    let mut dts: Vec<f64> = times_s.windows(2).map(|w| w[1] - w[0]).collect();
    dts.sort_by(f64::total_cmp);
    let median = if dts.len() % 2 == 1 {
        dts[dts.len() / 2]
    } else {
        0.5 * (dts[dts.len() / 2 - 1] + dts[dts.len() / 2])
    };
    let gaps = dts.iter().filter(|dt| **dt > 1.5 * median).count();
    (median, times_s[times_s.len() - 1] - times_s[0], gaps)
}

fn check_timing(parsed: &ParsedPoseLog, times_s: &[f64]) {
    let (median, duration, gaps) = timing(times_s);
    let track = &parsed.track;
    assert_eq!(parsed.frames_kept, times_s.len());
    assert_eq!(track.frames.len(), times_s.len());
    let parsed_duration = track.frames.last().unwrap().time_s;
    assert!(
        (parsed_duration - duration).abs() < 1e-6,
        "{parsed_duration} vs {duration}"
    );
    assert!((parsed.native_rate_hz - 1.0 / median).abs() < 1e-3 * parsed.native_rate_hz);
    assert_eq!(parsed.gaps.len(), gaps);
    assert_eq!(parsed.segments.len(), gaps + 1);
    assert!((track.time_origin_s - times_s[0]).abs() < 1e-6);
    assert!(track.frames.windows(2).all(|w| w[1].time_s > w[0].time_s));
    // One hemisphere throughout, so slerp between neighbours is safe.
    assert!(
        track
            .frames
            .windows(2)
            .all(|w| w[0].pose.rotation.dot(w[1].pose.rotation) > 0.0)
    );
}

/// The mean of a GL camera axis expressed in world coordinates.
fn mean_axis(parsed: &ParsedPoseLog, axis: DVec3) -> DVec3 {
    let frames = &parsed.track.frames;
    frames.iter().map(|f| f.pose.rotation * axis).sum::<DVec3>() / frames.len() as f64
}

/// Landscape hold: the image-down axis (−y of the GL camera) points down.
fn assert_landscape_upright(parsed: &ParsedPoseLog) {
    let down = mean_axis(parsed, DVec3::NEG_Y);
    assert!(
        down.dot(DVec3::NEG_Y) > 0.5,
        "image-down axis in world: {down}"
    );
}

/// Portrait hold: ARKit's camera x (the device's long axis, toward the
/// home button) points down.
fn assert_portrait_upright(parsed: &ParsedPoseLog) {
    let x = mean_axis(parsed, DVec3::X);
    assert!(x.dot(DVec3::NEG_Y) > 0.5, "camera x in world: {x}");
}

#[test]
fn arkit_data_logger() {
    let Some((_, parsed)) = load("arkit-data-logger/ARKit_camera_pose_LARR_letters.txt") else {
        return;
    };
    let rows = table(&sample("arkit-data-logger/ARKit_camera_pose_LARR_letters.txt").unwrap());
    assert_eq!(rows.len(), 1653);
    assert!(rows.iter().all(|r| r.len() == 13));
    let times: Vec<f64> = rows.iter().map(|r| r[0] * 1e-9).collect();
    assert_eq!(parsed.format, PoseLogFormat::ArkitDataLogger);
    assert_eq!(parsed.rows_read, 1653);
    check_timing(&parsed, &times);
    assert!((parsed.native_rate_hz - 60.0).abs() < 0.1);
    assert!(parsed.gaps.is_empty());
    // Last pose equals the file's last row (position, and camera x axis).
    let last = rows.last().unwrap();
    let pose = parsed.track.frames.last().unwrap().pose;
    assert!((pose.translation - DVec3::new(last[4], last[8], last[12])).length() < 1e-9);
    let x_axis = pose.rotation * DVec3::X;
    assert!((x_axis - DVec3::new(last[1], last[5], last[9])).length() < 1e-5);
    assert_eq!(parsed.track.world, SourceWorld::ArkitGravity);
    assert_portrait_upright(&parsed);
}

#[test]
fn ios_logger_with_frames() {
    let Some((input, parsed)) = load("ios_logger") else {
        return;
    };
    assert_eq!(parsed.format, PoseLogFormat::IosLogger);
    assert_eq!(parsed.source_file, "ARposes.txt");
    assert!(input.get("Frames.txt").is_some());
    let rows = table(&sample("ios_logger/ARposes.txt").unwrap());
    let frames = table(&sample("ios_logger/Frames.txt").unwrap());
    assert_eq!((rows.len(), frames.len()), (2617, 1309));
    let times: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    check_timing(&parsed, &times);
    assert_eq!(parsed.gaps.len(), 7);
    // Every Frames.txt time is also a pose time: all 1309 get intrinsics.
    let with_k: Vec<_> = parsed
        .track
        .frames
        .iter()
        .filter_map(|f| f.intrinsics.map(|k| (f.time_s, k)))
        .collect();
    assert_eq!(with_k.len(), frames.len());
    let first = with_k[0];
    assert!((first.0 - (frames[0][0] - rows[0][0])).abs() < 1e-6);
    assert!((first.1.fx - frames[0][2]).abs() < 1e-9 && (first.1.cy - frames[0][5]).abs() < 1e-9);
    // Scalar-first quaternion: the file's (qw, qx, qy, qz) up to sign.
    let r = &rows[10];
    let q = parsed.track.frames[10].pose.rotation;
    let file_q = glam::DQuat::from_xyzw(r[5], r[6], r[7], r[4]).normalize();
    assert!(q.dot(file_q).abs() > 1.0 - 1e-9);
    assert!(parsed.track.frames[0].pose.translation.length() > 0.1);
    assert_landscape_upright(&parsed);
}

fn stray_times(rel: &str) -> Vec<f64> {
    table(&sample(rel).unwrap()).iter().map(|r| r[0]).collect()
}

#[test]
fn stray_srivabhi22_fifteen_columns() {
    let rel = "stray/odometry_srivabhi22_first40.csv";
    let Some((_, parsed)) = load(rel) else {
        return;
    };
    assert_eq!(parsed.format, PoseLogFormat::StrayScanner);
    let times = stray_times(rel);
    assert_eq!(times.len(), 40);
    check_timing(&parsed, &times);
    assert!(
        !parsed.gaps.is_empty(),
        "dt of 33 and 50 ms are gaps at 60 Hz"
    );
    let rows = table(&sample(rel).unwrap());
    for (frame, row) in parsed.track.frames.iter().zip(&rows) {
        let k = frame.intrinsics.expect("per-frame intrinsics");
        assert_eq!(
            (k.fx, k.fy, k.cx, k.cy),
            (row[9], row[10], row[11], row[12])
        );
    }
    assert_portrait_upright(&parsed);
    assert!(!parsed.warnings.iter().any(|w| w.contains("image-down")));
}

#[test]
fn stray_husseinhhameed_convention_is_flagged() {
    let rel = "stray/odometry_husseinhhameed.csv";
    let Some((_, parsed)) = load(rel) else {
        return;
    };
    assert_eq!(parsed.format, PoseLogFormat::StrayScanner);
    let times = stray_times(rel);
    assert_eq!(times.len(), 32);
    check_timing(&parsed, &times);
    assert!(parsed.native_rate_hz > 0.9 && parsed.native_rate_hz < 1.1);
    // Read as documented (CV), the image-down axis points to world up: the
    // parser must say so rather than silently pick a convention.
    let down = mean_axis(&parsed, DVec3::NEG_Y);
    assert!(down.dot(DVec3::NEG_Y) < -0.5, "{down}");
    assert!(
        parsed.warnings.iter().any(|w| w.contains("image-down")),
        "{:?}",
        parsed.warnings
    );
    // With the override the same file reads as an upright landscape capture.
    let input = InputFiles::from_path(&sample(rel).unwrap(), &ZipLimits::default()).unwrap();
    let gl = parse_pose_log_with(
        &input,
        &ParseOptions {
            format: None,
            camera_axes: Some(CameraAxes::Gl),
        },
    )
    .unwrap();
    assert_landscape_upright(&gl);
    assert!(!gl.warnings.iter().any(|w| w.contains("image-down")));
    // Positions are not affected by the axis convention.
    for (a, b) in parsed.track.frames.iter().zip(&gl.track.frames) {
        assert_eq!(a.pose.translation, b.pose.translation);
    }
}

/// The real Stray rows cut down to the oldest 7-column layout (x..qw, no
/// timestamps), which the parser reads by deciding the camera axes from the
/// data: srivabhi22 (portrait, looking down) stays CV, decided from the view
/// direction; Husseinhhameed, whose CV image-down points to world up, reads
/// as GL, the same as the override gives.
#[test]
fn stray_rows_as_seven_columns_decide_the_camera_axes() {
    for (rel, gl) in [
        ("stray/odometry_srivabhi22_first40.csv", false),
        ("stray/odometry_husseinhhameed.csv", true),
    ] {
        let Some(path) = sample(rel) else {
            return;
        };
        let seven: String = table(&path)
            .iter()
            .map(|r| {
                let pose: Vec<String> = r[2..9].iter().map(f64::to_string).collect();
                pose.join(", ") + "\n"
            })
            .collect();
        let input =
            InputFiles::from_bytes("odometry.csv", seven.into_bytes(), &ZipLimits::default())
                .unwrap();
        let parsed = parse_pose_log(&input, None).unwrap();
        let cue = if gl {
            "read as GL (ARKit) camera axes (stray 7-column, detected: image-down points to world up"
        } else {
            "in CV camera axes converted to GL (stray 7-column, detected: the camera looks down"
        };
        assert!(
            parsed.conventions.contains(cue),
            "{rel}: {}",
            parsed.conventions
        );
        if gl {
            assert_landscape_upright(&parsed);
        } else {
            assert_portrait_upright(&parsed);
        }
        assert!(
            !parsed
                .warnings
                .iter()
                .any(|w| w.contains("image-down axis points"))
        );
    }
}

#[test]
fn stray_folder_with_two_logs_is_ambiguous() {
    let Some(path) = sample("stray") else {
        return;
    };
    let input = InputFiles::from_path(&path, &ZipLimits::default()).unwrap();
    let err = detect_format(&input).unwrap_err();
    assert!(
        matches!(err, PoseLogError::AmbiguousFormat { ref candidates } if candidates.len() == 2),
        "{err}"
    );
}

fn check_record3d(parsed: &ParsedPoseLog, metadata: &Path) {
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(metadata).unwrap()).unwrap();
    let poses = json["poses"].as_array().unwrap();
    let fps = json["fps"].as_f64().unwrap();
    assert_eq!(parsed.format, PoseLogFormat::Record3d);
    assert_eq!(parsed.track.world, SourceWorld::FirstCamera);
    assert_eq!(parsed.up_hint, None);
    let times: Vec<f64> = (0..poses.len()).map(|i| i as f64 / fps).collect();
    assert_eq!(poses.len(), 49);
    check_timing(parsed, &times);
    assert!((parsed.native_rate_hz - 60.0).abs() < 1e-6);
    let first = parsed.track.frames[0].pose;
    assert!(first.translation.length() < 1e-6 && first.rotation.xyz().length() < 1e-6);
    let p = poses[48].as_array().unwrap();
    let p: Vec<f64> = p.iter().map(|v| v.as_f64().unwrap()).collect();
    let last = parsed.track.frames[48].pose;
    assert!((last.translation - DVec3::new(p[4], p[5], p[6])).length() < 1e-12);
    let file_q = glam::DQuat::from_xyzw(p[0], p[1], p[2], p[3]).normalize();
    assert!(last.rotation.dot(file_q).abs() > 1.0 - 1e-12);
    let k = parsed.track.frames[0].intrinsics.unwrap();
    let file_k = json["K"].as_array().unwrap();
    assert_eq!(k.cx, file_k[6].as_f64().unwrap());
    assert_eq!(k.size, Some((720, 960)));
    // First-camera world: the first camera's image-down axis is world −y.
    assert_landscape_upright(parsed);
}

#[test]
fn record3d_r3d_and_extracted_metadata() {
    let Some((input, parsed)) = load("record3d/data.r3d") else {
        return;
    };
    assert_eq!(parsed.source_file, "metadata");
    assert_eq!(input.files.len(), 1);
    let metadata = sample("record3d/metadata_extracted_from_data.r3d.json").unwrap();
    check_record3d(&parsed, &metadata);
    let (_, from_json) = load("record3d/metadata_extracted_from_data.r3d.json").unwrap();
    check_record3d(&from_json, &metadata);
    assert_eq!(from_json.track, parsed.track);
}

#[test]
fn polycam_cameras_folder() {
    let Some((_, parsed)) = load("polycam") else {
        return;
    };
    assert_eq!(parsed.format, PoseLogFormat::PolycamRaw);
    assert_eq!(parsed.source_file, "cameras");
    let dir = sample("polycam/cameras").unwrap();
    let mut times = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(entry.unwrap().path()).unwrap()).unwrap();
        times.push(json["timestamp"].as_f64().unwrap() * 1e-6);
    }
    times.sort_by(f64::total_cmp);
    assert_eq!(times.len(), 3);
    check_timing(&parsed, &times);
    for f in &parsed.track.frames {
        let k = f.intrinsics.unwrap();
        assert_eq!(k.size, Some((1024, 768)));
        assert!(k.fx > 720.0 && k.fx < 724.0);
    }
    assert_portrait_upright(&parsed);
}

/// Every file in the sample tree is either a pose log detected as its
/// format, or a companion file listed here; a new sample fails this test
/// until it is listed.
#[test]
fn every_sample_file_is_detected() {
    let Some(root) = sample("") else {
        return;
    };
    let expected: &[(&str, Option<PoseLogFormat>)] = &[
        ("README.txt", None),
        (
            "arkit-data-logger/ARKit_camera_pose_LARR_letters.txt",
            Some(PoseLogFormat::ArkitDataLogger),
        ),
        ("arkit-data-logger/README.txt", None),
        ("ios_logger/ARposes.txt", Some(PoseLogFormat::IosLogger)),
        ("ios_logger/Frames.txt", None),
        ("ios_logger/README.txt", None),
        ("polycam/README.txt", None),
        (
            "polycam/cameras/60115705957.json",
            Some(PoseLogFormat::PolycamRaw),
        ),
        (
            "polycam/cameras/60121823099.json",
            Some(PoseLogFormat::PolycamRaw),
        ),
        (
            "polycam/cameras/60122639828.json",
            Some(PoseLogFormat::PolycamRaw),
        ),
        ("record3d/README.txt", None),
        ("record3d/data.r3d", Some(PoseLogFormat::Record3d)),
        (
            "record3d/metadata_extracted_from_data.r3d.json",
            Some(PoseLogFormat::Record3d),
        ),
        ("stray/README.txt", None),
        ("stray/camera_matrix_srivabhi22.csv", None),
        (
            "stray/odometry_husseinhhameed.csv",
            Some(PoseLogFormat::StrayScanner),
        ),
        (
            "stray/odometry_srivabhi22_first40.csv",
            Some(PoseLogFormat::StrayScanner),
        ),
    ];
    let mut found = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                found.push(
                    path.strip_prefix(&root)
                        .unwrap()
                        .to_string_lossy()
                        .replace('\\', "/"),
                );
            }
        }
    }
    found.sort();
    let listed: Vec<&str> = expected.iter().map(|(p, _)| *p).collect();
    assert_eq!(found, listed, "sample tree changed: update this table");
    for (rel, format) in expected {
        let input = InputFiles::from_path(&root.join(rel), &ZipLimits::default()).unwrap();
        match (format, detect_format(&input)) {
            (Some(want), Ok((got, _))) => {
                assert_eq!(got, *want, "{rel}");
                match parse_pose_log(&input, None) {
                    Ok(parsed) => assert!(parsed.frames_kept >= 2, "{rel}"),
                    // One Polycam keyframe on its own is a single pose.
                    Err(PoseLogError::TooFewFrames { found: 1, .. })
                        if *want == PoseLogFormat::PolycamRaw => {}
                    Err(e) => panic!("{rel}: {e}"),
                }
            }
            (None, Err(PoseLogError::UnknownFormat { .. })) => {}
            (want, got) => panic!("{rel}: expected {want:?}, got {got:?}"),
        }
    }
}
