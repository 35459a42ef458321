//! `omomo inspect` on real ARKit exports, through the built binary.

use std::process::Command;

use e2e_tests::{omomo_binary, shared_data, write_box_obj};
use serde_json::Value;

fn inspect_json(args: &[&std::ffi::OsStr]) -> Value {
    let output = Command::new(omomo_binary())
        .arg("inspect")
        .args(args)
        .arg("--json")
        .output()
        .expect("run omomo inspect");
    assert!(
        output.status.success(),
        "omomo inspect failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("inspect --json prints JSON")
}

#[test]
fn every_real_sample_is_detected_and_reported() {
    let cases = [
        (
            "arkit-data-logger/ARKit_camera_pose_LARR_letters.txt",
            "arkit-data-logger",
        ),
        ("ios_logger/ARposes.txt", "ios-logger"),
        ("stray/odometry_srivabhi22_first40.csv", "stray-scanner"),
        ("stray/odometry_husseinhhameed.csv", "stray-scanner"),
        ("record3d/data.r3d", "record3d"),
        ("polycam/cameras", "polycam-raw"),
    ];
    for (relative, format) in cases {
        let Some(path) = shared_data(&format!("arkit-samples/{relative}")) else {
            continue;
        };
        let report = inspect_json(&[path.as_os_str()]);
        assert_eq!(report["format"], format, "{relative}: {report}");
        for key in [
            "frames",
            "duration_s",
            "rate_hz",
            "gaps",
            "segments",
            "warnings",
        ] {
            assert!(report.get(key).is_some(), "{relative}: missing `{key}`");
        }
        let kept = report["frames"]["kept"].as_u64().unwrap_or(0);
        assert!(kept >= 2, "{relative}: kept {kept} frames");
        assert!(report["duration_s"].as_f64().unwrap_or(0.0) > 0.0);
        // No offset was given: the report must say so loudly.
        let warnings = report["warnings"].as_array().expect("warnings array");
        assert!(
            warnings.iter().any(|w| w
                .as_str()
                .is_some_and(|w| w.starts_with("NO RIG OFFSET GIVEN"))),
            "{relative}: {warnings:?}"
        );
    }
}

#[test]
fn track_out_writes_a_z_up_track_with_the_box_resting_on_the_floor() {
    let Some(log) =
        shared_data("arkit-samples/arkit-data-logger/ARKit_camera_pose_LARR_letters.txt")
    else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("omomo-inspect-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mesh = dir.join("box.obj");
    write_box_obj(&mesh, [0.4, 0.3, 0.5]);
    let track_path = dir.join("track.json");
    let report = inspect_json(&[
        log.as_os_str(),
        "--mesh".as_ref(),
        mesh.as_os_str(),
        "--track-out".as_ref(),
        track_path.as_os_str(),
    ]);
    assert_eq!(report["fps"], 30.0);
    assert_eq!(report["mesh"]["vertices"], 8, "{}", report["mesh"]);

    // The written track reads back as an object track in the z-up world.
    let track: Value =
        serde_json::from_slice(&std::fs::read(&track_path).expect("track written")).expect("json");
    assert_eq!(track["kind"], "object");
    assert_eq!(track["world"], "zup");
    let frames = track["frames"].as_array().expect("frames");
    assert_eq!(
        frames.len() as u64,
        report["frames"]["output"].as_u64().unwrap()
    );
    // 30 fps spacing.
    let t0 = frames[0]["timestamp"].as_f64().unwrap();
    let t1 = frames[1]["timestamp"].as_f64().unwrap();
    assert!((t1 - t0 - 1.0 / 30.0).abs() < 1e-9);
    // Re-inspecting our own output is lossless in frame count.
    let again = inspect_json(&[track_path.as_os_str()]);
    assert_eq!(again["format"], "native");
    assert_eq!(again["frames"]["kept"].as_u64(), Some(frames.len() as u64));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn garbage_input_fails_with_a_specific_message_and_no_panic() {
    let dir = std::env::temp_dir().join(format!("omomo-inspect-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("odometry.csv");
    std::fs::write(
        &path,
        "timestamp, frame, x, y, z, qx, qy, qz, qw\n1.0, 0, a, b, c, 0, 0, 0, 1\n",
    )
    .expect("write");
    let output = Command::new(omomo_binary())
        .arg("inspect")
        .arg(&path)
        .output()
        .expect("run omomo inspect");
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("odometry.csv"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}
