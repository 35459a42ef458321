//! End to end on the real ARKit samples in `../shared/data/arkit-samples`
//! with a generated box mesh: pose log → 30 fps z-up object track with the
//! floor at z = 0. Skips quietly when the samples are missing, unless
//! `OMOMO_SHARED_DATA` is set.

mod mesh_fixtures;

use std::path::{Path, PathBuf};

use capture_format::floor::{FloorMethod, GravityMethod};
use capture_format::geometry::yup_to_zup;
use capture_format::mesh::MeshUnit;
use capture_format::{
    CaptureOptions, InputFiles, ObjectMesh, RigidPose, ZipLimits, load_capture, parse_pose_log,
};
use glam::DVec3;

fn sample(relative: &str) -> Option<PathBuf> {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/data/arkit-samples"
    ))
    .join(relative);
    if path.exists() {
        return Some(path);
    }
    if std::env::var_os("OMOMO_SHARED_DATA").is_some() {
        panic!("OMOMO_SHARED_DATA is set but {} is missing", path.display());
    }
    eprintln!("skipping: {} not found", path.display());
    None
}

/// A 40 × 30 × 20 cm box in a y-up OBJ, in centimetres (as CAD tools write).
fn box_obj_cm() -> Vec<u8> {
    let (v, f) = mesh_fixtures::box_mesh([-20.0, 0.0, -15.0], [20.0, 30.0, 15.0]);
    mesh_fixtures::obj(&v, &f, false).into_bytes()
}

fn lowest_z(mesh: &ObjectMesh, pose: &RigidPose) -> f64 {
    mesh.vertices
        .iter()
        .map(|v| pose.transform_point(v.as_dvec3()).z)
        .fold(f64::INFINITY, f64::min)
}

const OFFSET: &[u8] = br#"{"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl",
    "translation": [0.0, 0.05, 0.2], "rotation": [0, 0, 0, 1], "mesh": "box.obj"}"#;

#[test]
fn arkit_data_logger_sample_becomes_a_30fps_object_track_on_the_floor() {
    let Some(path) = sample("arkit-data-logger/ARKit_camera_pose_LARR_letters.txt") else {
        return;
    };
    let input = InputFiles::from_path(&path, &ZipLimits::default()).unwrap();
    let parsed = parse_pose_log(&input, None).unwrap();
    let capture = load_capture(
        &input,
        "box.obj",
        &box_obj_cm(),
        Some(OFFSET),
        &CaptureOptions::default(),
    )
    .unwrap();
    let (track, report, mesh) = (&capture.track, &capture.report, &capture.mesh);

    assert_eq!(track.fps, 30.0);
    assert_eq!(report.gravity.method, GravityMethod::ArkitGravity);
    assert_eq!(report.floor.method, FloorMethod::LowestVertexAtFirstFrame);
    // The first-frame lowest vertex is on the floor.
    let first = &track.segments[0].poses[0];
    assert!(
        lowest_z(mesh, first).abs() < 1e-6,
        "{}",
        lowest_z(mesh, first)
    );

    let frames = &parsed.track.frames;
    let duration = frames.last().unwrap().time_s - frames[0].time_s;
    assert!((report.duration_s - duration).abs() < 1e-9);
    // 1653 rows at a steady 60 Hz: about 27.5 s.
    assert!((27.0..28.0).contains(&duration), "{duration}");
    assert!((report.rate_hz - 60.0).abs() < 1.0, "{}", report.rate_hz);
    // Every segment is sampled at exactly 1/30 s and covers its source span.
    let mut covered = 0.0;
    for (segment, seg_report) in track.segments.iter().zip(&report.segments) {
        assert_eq!(segment.poses.len(), seg_report.frames);
        assert!(segment.poses.iter().all(|p| p.translation.is_finite()));
        covered += seg_report.duration_s;
    }
    assert!(
        covered <= duration + 1e-9 && covered > duration - 0.5,
        "{covered} of {duration}"
    );
    let expected_frames = (duration * 30.0).floor() as usize + 1;
    assert!(track.frame_count() <= expected_frames);
    assert!(track.frame_count() + 15 * track.segments.len() >= expected_frames);

    // The mesh was in cm and was detected as such.
    let mesh_report = report.mesh.as_ref().unwrap();
    assert_eq!(mesh_report.unit, MeshUnit::Centimetre);
    assert!(report.warnings.iter().any(|w| w.starts_with("mesh: ")));
    assert_eq!(report.offset.mesh.as_deref(), Some("box.obj"));

    // The first output pose is the first camera pose times inv(T_obj_cam)
    // (the mesh file's frame), carried into the internal object frame,
    // turned to z up and shifted by the floor.
    let offset = capture_format::parse_rig_offset(OFFSET)
        .unwrap()
        .obj_from_cam;
    let file_from_obj = RigidPose::new(
        report.mesh_frame.up_axis.object_from_file().inverse(),
        DVec3::ZERO,
    );
    let expected = RigidPose::new(yup_to_zup(), -DVec3::Z * report.floor.height_m)
        .mul(&frames[0].pose.mul(&offset.inverse()).mul(&file_from_obj));
    assert!((first.translation - expected.translation).length() < 1e-9);
    assert!(first.rotation.dot(expected.rotation).abs() > 1.0 - 1e-12);
    // This capture moves the phone ~0.5 m down after the first frame (it
    // writes letters in the air), so the object dips below the floor and the
    // report must say so.
    let lowest = track
        .segments
        .iter()
        .flat_map(|s| &s.poses)
        .map(|p| lowest_z(mesh, p))
        .fold(f64::INFINITY, f64::min);
    assert!(lowest < -0.05, "{lowest}");
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("below the floor"))
    );
    eprintln!("{}", report.to_text());
    let json = report.to_json();
    assert_eq!(json["format"], parsed.format.name());
    assert_eq!(json["frames"]["read"], parsed.rows_read);
    assert!(report.to_text().contains("gravity: arkit_gravity"));
}

#[test]
fn every_real_sample_builds_a_capture() {
    let samples = [
        "ios_logger",
        "stray/odometry_srivabhi22_first40.csv",
        "stray/odometry_husseinhhameed.csv",
        "record3d/data.r3d",
        "polycam/cameras",
    ];
    for relative in samples {
        let Some(path) = sample(relative) else {
            continue;
        };
        let input = InputFiles::from_path(&path, &ZipLimits::default()).unwrap();
        let capture = load_capture(
            &input,
            "box.obj",
            &box_obj_cm(),
            None,
            &CaptureOptions::default(),
        );
        let capture = match capture {
            Ok(capture) => capture,
            // Polycam's three keyframes are seconds apart: a known, reported failure.
            Err(e) if relative.starts_with("polycam") => {
                assert!(e.to_string().contains("no segment"), "{relative}: {e}");
                continue;
            }
            Err(e) => panic!("{relative}: {e}"),
        };
        let report = &capture.report;
        eprintln!("--- {relative}\n{}", report.to_text());
        assert!(
            report.warnings[0].starts_with("NO RIG OFFSET GIVEN"),
            "{relative}"
        );
        let first = &capture.track.segments[0].poses[0];
        if report.floor.method == FloorMethod::LowestVertexAtFirstFrame {
            assert!(lowest_z(&capture.mesh, first).abs() < 1e-6, "{relative}");
        }
        if relative.starts_with("record3d") {
            assert!(
                matches!(report.gravity.method, GravityMethod::CameraUpAxis { .. }),
                "{relative}: {:?}",
                report.gravity.method
            );
        }
        assert_eq!(capture.track.fps, 30.0);
    }
}
