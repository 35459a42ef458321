//! `build_capture` on synthetic pose logs with known answers: the object
//! track comes out in the z-up floor frame at 30 fps, long gaps are never
//! bridged, and every assumption shows up in the report.

// Segments are frame ranges; a one-segment `vec![0..n]` is meant.
#![allow(clippy::single_range_in_vec_init)]

use std::ops::Range;

use capture_format::clean::{Gap, TimeUnit};
use capture_format::floor::{FloorMethod, GravityMethod};
use capture_format::geometry::yup_to_zup;
use capture_format::offset::{CameraAxes, OffsetSource, RigOffset};
use capture_format::{
    CameraFrame, CameraTrack, CaptureError, CaptureOptions, MeshFrame, ObjectMesh, ParsedPoseLog,
    PoseKind, PoseLogFormat, RigidPose, SourceWorld, TrackingState, build_capture,
};
use glam::{DQuat, DVec3, Vec3};

/// A 0.4 × 0.3 × 0.2 m box (internal z up) with its origin 0.1 m above its base.
fn box_mesh() -> ObjectMesh {
    let mut vertices = Vec::new();
    for i in 0..8 {
        vertices.push(Vec3::new(
            if i & 1 == 0 { -0.2 } else { 0.2 },
            if i & 2 == 0 { -0.15 } else { 0.15 },
            if i & 4 == 0 { -0.1 } else { 0.1 },
        ));
    }
    ObjectMesh {
        vertices,
        faces: vec![[0, 1, 2], [1, 3, 2], [4, 6, 5], [5, 6, 7]],
    }
}

/// Object-to-world in the ARKit (y-up) world: lifted and turned over time.
fn object_at(t: f64) -> RigidPose {
    RigidPose::new(
        DQuat::from_rotation_y(0.4 * t) * DQuat::from_rotation_x(-std::f64::consts::FRAC_PI_2),
        DVec3::new(0.3 * t, 0.5 + 0.1 * t, -1.0),
    )
}

fn offset() -> RigidPose {
    RigidPose::new(DQuat::from_rotation_z(0.3), DVec3::new(0.05, 0.1, 0.12))
}

fn log(
    times: &[f64],
    pose_of: impl Fn(f64) -> RigidPose,
    world: SourceWorld,
    kind: PoseKind,
    segments: Vec<Range<usize>>,
) -> ParsedPoseLog {
    let frames = times
        .iter()
        .map(|&t| CameraFrame {
            time_s: t,
            pose: pose_of(t),
            intrinsics: None,
            tracking: TrackingState::Unknown,
        })
        .collect::<Vec<_>>();
    ParsedPoseLog {
        format: PoseLogFormat::ArkitDataLogger,
        kind,
        track: CameraTrack {
            frames,
            world,
            time_origin_s: 1000.0,
        },
        source_file: "synthetic.txt".to_string(),
        conventions: "synthetic".to_string(),
        time_unit: TimeUnit::Seconds,
        rows_read: times.len(),
        frames_kept: times.len(),
        dropped: Vec::new(),
        tracking_loss: Vec::new(),
        segments,
        gaps: Vec::new(),
        native_rate_hz: 60.0,
        floor_heights: Vec::new(),
        up_hint: None,
        warnings: Vec::new(),
    }
}

fn camera_log(times: &[f64], segments: Vec<Range<usize>>) -> ParsedPoseLog {
    log(
        times,
        |t| object_at(t).mul(&offset()),
        SourceWorld::ArkitGravity,
        PoseKind::Camera,
        segments,
    )
}

fn times_60hz(n: usize) -> Vec<f64> {
    (0..n).map(|k| k as f64 / 60.0).collect()
}

fn lowest_z(mesh: &ObjectMesh, pose: &RigidPose) -> f64 {
    mesh.vertices
        .iter()
        .map(|v| pose.transform_point(v.as_dvec3()).z)
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn camera_poses_become_object_poses_in_the_z_up_floor_frame() {
    let times = times_60hz(121);
    let pose_log = camera_log(&times, vec![0..121]);
    let given = RigOffset::new(offset(), CameraAxes::Gl, OffsetSource::Given);
    let mesh = box_mesh();
    let (track, report) = build_capture(
        &pose_log,
        &mesh,
        MeshFrame::INTERNAL,
        Some(&given),
        &CaptureOptions::default(),
    )
    .unwrap();

    assert_eq!(track.fps, 30.0);
    assert_eq!(track.segments.len(), 1);
    let poses = &track.segments[0].poses;
    assert_eq!(poses.len(), 61);
    // Floor by default: the object's lowest vertex at frame 0 is on z = 0.
    assert!(lowest_z(&mesh, &poses[0]).abs() < 1e-9);
    let floor = report.floor.height_m;
    for (k, pose) in poses.iter().enumerate() {
        let t = k as f64 / 30.0;
        let expected = RigidPose::new(yup_to_zup(), -DVec3::Z * floor).mul(&object_at(t));
        assert!(
            pose.rotation.dot(expected.rotation).abs() > 1.0 - 1e-12,
            "frame {k}"
        );
        assert!(
            (pose.translation - expected.translation).length() < 1e-6,
            "frame {k}"
        );
    }
    // The object rose 0.1 m/s along ARKit +y, which is internal +z.
    let rise = poses[60].translation.z - poses[0].translation.z;
    assert!((rise - 0.2).abs() < 1e-9, "rise {rise}");

    assert_eq!(report.gravity.method, GravityMethod::ArkitGravity);
    assert_eq!(report.floor.method, FloorMethod::LowestVertexAtFirstFrame);
    assert_eq!(report.offset.source, OffsetSource::Given);
    assert!(report.offset.applied);
    assert!((report.duration_s - 2.0).abs() < 1e-12);
    assert_eq!(report.segments.len(), 1);
    assert_eq!(report.segments[0].frames, 61);
    assert_eq!(report.output_frames(), 61);
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
}

#[test]
fn missing_offset_is_reported_loudly_and_first() {
    let times = times_60hz(31);
    let pose_log = camera_log(&times, vec![0..31]);
    let (track, report) = build_capture(
        &pose_log,
        &box_mesh(),
        MeshFrame::INTERNAL,
        None,
        &CaptureOptions::default(),
    )
    .unwrap();
    assert!(
        report.warnings[0].starts_with("NO RIG OFFSET GIVEN"),
        "{:?}",
        report.warnings
    );
    assert_eq!(report.offset.source, OffsetSource::Default);
    // With the identity default, the object pose is the camera pose (z-up).
    let camera0 = yup_to_zup() * object_at(0.0).mul(&offset()).rotation;
    assert!(track.segments[0].poses[0].rotation.dot(camera0).abs() > 1.0 - 1e-12);
    let json = report.to_json();
    assert_eq!(json["offset"]["source"], "default_identity");
    assert!(report.to_text().contains("WARNING: NO RIG OFFSET GIVEN"));
}

#[test]
fn segments_are_resampled_separately_and_short_ones_dropped() {
    // 0-1 s, a 0.5 s gap, 1.5-2.5 s, a gap, then a lone frame.
    let mut times: Vec<f64> = (0..=60).map(|k| k as f64 / 60.0).collect();
    times.extend((0..=60).map(|k| 1.5 + k as f64 / 60.0));
    times.push(4.0);
    let mut pose_log = camera_log(&times, vec![0..61, 61..122, 122..123]);
    pose_log.gaps = vec![
        Gap {
            after_time_s: 1.0,
            duration_s: 0.5,
        },
        Gap {
            after_time_s: 2.5,
            duration_s: 1.5,
        },
    ];
    let given = RigOffset::new(offset(), CameraAxes::Gl, OffsetSource::Given);
    let opts = CaptureOptions {
        floor_height: Some(0.0),
        ..CaptureOptions::default()
    };
    let (track, report) = build_capture(
        &pose_log,
        &box_mesh(),
        MeshFrame::INTERNAL,
        Some(&given),
        &opts,
    )
    .unwrap();
    assert_eq!(track.segments.len(), 2);
    assert_eq!(track.segments[0].start_time_s, 0.0);
    assert_eq!(track.segments[1].start_time_s, 1.5);
    assert_eq!(track.segments[0].poses.len(), 31);
    assert_eq!(track.segments[1].poses.len(), 31);
    // Nothing is invented inside the gap: segment 0 ends at 1.0 s exactly.
    let end = track.segments[0].poses.last().unwrap();
    let expected = RigidPose::new(yup_to_zup(), DVec3::ZERO).mul(&object_at(1.0));
    assert!((end.translation - expected.translation).length() < 1e-9);
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.starts_with("dropped a segment at 4.000 s"))
    );
    assert_eq!(report.floor.method, FloorMethod::Given);
    let json = report.to_json();
    assert_eq!(json["segments"].as_array().unwrap().len(), 2);
    assert_eq!(json["gaps"].as_array().unwrap().len(), 2);
    assert_eq!(json["gaps"][1]["duration_s"], 1.5);
    assert_eq!(json["frames"]["output"], 62);
}

#[test]
fn floor_anchors_set_the_floor_and_sinking_objects_warn() {
    let times = times_60hz(61);
    let mut pose_log = camera_log(&times, vec![0..61]);
    // Anchors 0.3 m above the object's base at frame 0: it sinks below.
    let given = RigOffset::new(offset(), CameraAxes::Gl, OffsetSource::Given);
    let base = lowest_z(
        &box_mesh(),
        &RigidPose::new(yup_to_zup(), DVec3::ZERO).mul(&object_at(0.0)),
    );
    pose_log.floor_heights = vec![base + 0.3, base + 0.5];
    let (track, report) = build_capture(
        &pose_log,
        &box_mesh(),
        MeshFrame::INTERNAL,
        Some(&given),
        &CaptureOptions::default(),
    )
    .unwrap();
    assert_eq!(report.floor.method, FloorMethod::FloorAnchors { count: 2 });
    assert!((report.floor.height_m - (base + 0.3)).abs() < 1e-12);
    assert!((lowest_z(&box_mesh(), &track.segments[0].poses[0]) + 0.3).abs() < 1e-9);
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("below the floor")),
        "{:?}",
        report.warnings
    );
    assert_eq!(report.to_json()["floor"]["anchors"], 2);
}

#[test]
fn object_pose_logs_skip_the_offset() {
    let times = times_60hz(31);
    let pose_log = log(
        &times,
        object_at,
        SourceWorld::ArkitGravity,
        PoseKind::Object,
        vec![],
    );
    let given = RigOffset::new(offset(), CameraAxes::Gl, OffsetSource::Given);
    let (track, report) = build_capture(
        &pose_log,
        &box_mesh(),
        MeshFrame::INTERNAL,
        Some(&given),
        &CaptureOptions::default(),
    )
    .unwrap();
    assert!(!report.offset.applied);
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.starts_with("rig offset ignored"))
    );
    let expected = yup_to_zup() * object_at(0.5).rotation;
    assert!(track.segments[0].poses[15].rotation.dot(expected).abs() > 1.0 - 1e-12);
}

#[test]
fn first_camera_worlds_use_the_given_up_or_an_estimate() {
    // A Record3D-like world: tilted 0.4 rad about x relative to gravity.
    let tilt = DQuat::from_rotation_x(0.4);
    let up = tilt * DVec3::Y;
    let times = times_60hz(61);
    // The phone pans about true up while staying upright.
    let camera = move |t: f64| {
        RigidPose::new(
            DQuat::from_axis_angle(up, 2.0 * t) * tilt,
            DVec3::new(0.0, 0.0, t),
        )
    };
    let pose_log = log(
        &times,
        camera,
        SourceWorld::FirstCamera,
        PoseKind::Camera,
        vec![0..61],
    );
    let (track, report) = build_capture(
        &pose_log,
        &box_mesh(),
        MeshFrame::INTERNAL,
        None,
        &CaptureOptions {
            up: Some(up * 3.0),
            ..CaptureOptions::default()
        },
    )
    .unwrap();
    assert_eq!(report.gravity.method, GravityMethod::Given);
    // World up maps to internal +z, so the panning axis is vertical now.
    let q = track.segments[0].poses[30].rotation * track.segments[0].poses[0].rotation.inverse();
    let (axis, angle) = q.to_axis_angle();
    assert!(
        (axis.z.abs() - 1.0).abs() < 1e-9 && (angle - 2.0).abs() < 1e-9,
        "{axis} {angle}"
    );

    let (_, report) = build_capture(
        &pose_log,
        &box_mesh(),
        MeshFrame::INTERNAL,
        None,
        &CaptureOptions::default(),
    )
    .unwrap();
    assert!(matches!(
        report.gravity.method,
        GravityMethod::CameraUpAxis { .. }
    ));
    assert!((report.gravity.up_source - up).length() < 1e-9);
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.starts_with("up direction ESTIMATED"))
    );
    assert_eq!(
        report.to_json()["gravity"]["method"],
        "camera_up_axis_estimate"
    );

    // Object poses in a world without gravity are levelled by the object's
    // own up at its first frame (it never rests here, and the report says so);
    // without a mesh to stand on the floor they cannot be levelled.
    let pose_log = log(
        &times,
        camera,
        SourceWorld::FirstCamera,
        PoseKind::Object,
        vec![],
    );
    let (_, report) = build_capture(
        &pose_log,
        &box_mesh(),
        MeshFrame::INTERNAL,
        None,
        &CaptureOptions::default(),
    )
    .unwrap();
    assert_eq!(report.gravity.method.name(), "object_at_rest");
    assert!((report.gravity.up_source - camera(0.0).rotation * DVec3::Z).length() < 1e-9);
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("never stays still")),
        "{:?}",
        report.warnings
    );
    let point = ObjectMesh {
        vertices: vec![Vec3::ZERO],
        faces: Vec::new(),
    };
    let err = build_capture(
        &pose_log,
        &point,
        MeshFrame::INTERNAL,
        None,
        &CaptureOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(err, CaptureError::Gravity { .. }), "{err}");
}

#[test]
fn invalid_inputs_fail_with_specific_errors() {
    let times = times_60hz(61);
    let mesh = box_mesh();
    let ok_log = camera_log(&times, vec![0..61]);
    let long = CaptureOptions {
        max_duration_s: 0.5,
        ..CaptureOptions::default()
    };
    let err = build_capture(&ok_log, &mesh, MeshFrame::INTERNAL, None, &long).unwrap_err();
    assert!(matches!(err, CaptureError::TooLong { .. }), "{err}");
    for fps in [0.0, -30.0, f64::NAN, 1e6] {
        let opts = CaptureOptions {
            fps,
            ..CaptureOptions::default()
        };
        let err = build_capture(&ok_log, &mesh, MeshFrame::INTERNAL, None, &opts).unwrap_err();
        assert!(
            matches!(err, CaptureError::InvalidOption { field: "fps", .. }),
            "{err}"
        );
    }
    let err = build_capture(
        &camera_log(&[], vec![]),
        &mesh,
        MeshFrame::INTERNAL,
        None,
        &CaptureOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(err, CaptureError::NoFrames { .. }), "{err}");
    let err = build_capture(
        &camera_log(&times, vec![0..99]),
        &mesh,
        MeshFrame::INTERNAL,
        None,
        &CaptureOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(err, CaptureError::InvalidSegment { index: 0, .. }),
        "{err}"
    );
    // Two frames 10 ms apart give one frame at 30 fps: nothing usable.
    let err = build_capture(
        &camera_log(&[0.0, 0.01], vec![0..2]),
        &mesh,
        MeshFrame::INTERNAL,
        None,
        &CaptureOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(err, CaptureError::NoUsableSegment { .. }), "{err}");
    let err = build_capture(
        &ok_log,
        &mesh,
        MeshFrame::INTERNAL,
        None,
        &CaptureOptions {
            floor_height: Some(f64::INFINITY),
            ..CaptureOptions::default()
        },
    )
    .unwrap_err();
    assert!(matches!(err, CaptureError::Floor { .. }), "{err}");
}

#[test]
fn report_json_has_the_documented_keys() {
    let times = times_60hz(61);
    let (_, report) = build_capture(
        &camera_log(&times, vec![0..61]),
        &box_mesh(),
        MeshFrame::INTERNAL,
        None,
        &CaptureOptions::default(),
    )
    .unwrap();
    let json = report.to_json();
    for key in [
        "report_version",
        "format",
        "pose_kind",
        "conventions",
        "source_file",
        "time_unit",
        "frames",
        "duration_s",
        "rate_hz",
        "gaps",
        "tracking_loss",
        "segments",
        "gravity",
        "floor",
        "offset",
        "mesh",
        "fps",
        "warnings",
    ] {
        assert!(json.get(key).is_some(), "missing {key}");
    }
    assert_eq!(json["format"], PoseLogFormat::ArkitDataLogger.name());
    assert_eq!(json["frames"]["read"], 61);
    assert_eq!(json["rate_hz"], 60.0);
    assert_eq!(json["fps"], 30.0);
    assert_eq!(json["gravity"]["method"], "arkit_gravity");
    assert_eq!(json["floor"]["method"], "object_on_floor_at_first_frame");
    let text = report.to_text();
    assert!(
        text.contains("61 read, 61 kept, 31 output at 30 fps"),
        "{text}"
    );
    assert!(text.contains("floor: object_on_floor_at_first_frame"));
}

#[test]
fn short_gaps_are_bridged_unless_tracking_was_lost() {
    // 60 Hz with one dropped frame at 0.5 s (a 33 ms step): the parser splits there.
    let times: Vec<f64> = (0..=60)
        .filter(|&k| k != 30)
        .map(|k| k as f64 / 60.0)
        .collect();
    let segments = vec![0..30, 30..60];
    let given = RigOffset::new(offset(), CameraAxes::Gl, OffsetSource::Given);
    let opts = CaptureOptions {
        floor_height: Some(0.0),
        ..CaptureOptions::default()
    };
    let pose_log = camera_log(&times, segments.clone());
    let (track, report) = build_capture(
        &pose_log,
        &box_mesh(),
        MeshFrame::INTERNAL,
        Some(&given),
        &opts,
    )
    .unwrap();
    assert_eq!(track.segments.len(), 1);
    assert_eq!(track.segments[0].poses.len(), 31);
    assert_eq!(report.segments[0].bridged_gaps, 1);
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.starts_with("interpolated across 1 short gaps"))
    );
    // The bridged frame at 0.5 s is the true pose (constant velocity here).
    let mid = &track.segments[0].poses[15];
    let expected = RigidPose::new(yup_to_zup(), DVec3::ZERO).mul(&object_at(0.5));
    assert!((mid.translation - expected.translation).length() < 1e-9);

    // Tracking was lost in the gap: never interpolated.
    let mut lost = camera_log(&times, segments.clone());
    lost.tracking_loss = vec![(0.5, 0.5)];
    let (track, _) =
        build_capture(&lost, &box_mesh(), MeshFrame::INTERNAL, Some(&given), &opts).unwrap();
    assert_eq!(track.segments.len(), 2);

    // Bridging switched off.
    let off = CaptureOptions {
        max_bridged_gap_s: 0.0,
        ..opts.clone()
    };
    let (track, report) = build_capture(
        &pose_log,
        &box_mesh(),
        MeshFrame::INTERNAL,
        Some(&given),
        &off,
    )
    .unwrap();
    assert_eq!(track.segments.len(), 2);
    assert_eq!(report.to_json()["segments"][0]["bridged_gaps"], 0);
}
