//! The object exactly as the user gave it: `world_vertex(t) = T_world_obj(t) · v`
//! for `v` as written in the mesh file, whatever the file's up axis and
//! format, for native object tracks and for camera logs with a rig offset;
//! and gravity from the object at rest in worlds without it (Record3D).
//!
//! Fixtures and truth come from `tools/gen_object_frame_fixtures.py` (scipy,
//! independent of this crate): one 0.4 × 0.3 × 0.5 m box, lifted, carried,
//! tilted up to 20° and set down, a phone on its side 12° off its up.

use std::path::{Path, PathBuf};

use capture_format::floor::GravityMethod;
use capture_format::{
    Capture, CaptureOptions, InputFiles, MeshFrame, ObjectMesh, UpAxis, UpAxisSource, ZipLimits,
    build_capture, load_capture, load_mesh, parse_pose_log, parse_rig_offset,
};
use glam::DVec3;
use serde_json::Value;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/object_frame")
        .join(name)
}

fn read(name: &str) -> Vec<u8> {
    std::fs::read(fixture(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

struct Truth {
    times_s: Vec<f64>,
    /// Per output frame, the box's 8 vertices in the z-up world (floor 0).
    world: Vec<Vec<DVec3>>,
    box_height_m: f64,
    record3d_up: DVec3,
}

fn truth() -> Truth {
    let doc: Value = serde_json::from_slice(&read("truth.json")).expect("truth.json");
    let v3 = |v: &Value| {
        DVec3::new(
            v[0].as_f64().unwrap(),
            v[1].as_f64().unwrap(),
            v[2].as_f64().unwrap(),
        )
    };
    Truth {
        times_s: doc["times_s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_f64().unwrap())
            .collect(),
        world: doc["world_vertices"]
            .as_array()
            .unwrap()
            .iter()
            .map(|frame| frame.as_array().unwrap().iter().map(v3).collect())
            .collect(),
        box_height_m: doc["box_size_m"][2].as_f64().unwrap(),
        record3d_up: v3(&doc["record3d_up_in_world"]),
    }
}

fn options(up_axis: Option<UpAxis>) -> CaptureOptions {
    let mut opts = CaptureOptions::default();
    opts.mesh.up_axis = up_axis;
    opts
}

fn load(log: &str, mesh: &str, offset: Option<&str>, up_axis: Option<UpAxis>) -> Capture {
    let input = InputFiles::from_path(&fixture(log), &ZipLimits::default()).expect("pose log");
    let offset = offset.map(read);
    load_capture(
        &input,
        mesh,
        &read(mesh),
        offset.as_deref(),
        &options(up_axis),
    )
    .unwrap_or_else(|e| panic!("{log} + {mesh}: {e}"))
}

/// World vertices of every output frame, in mesh (= file) vertex order.
fn world_vertices(track: &capture_format::ObjectTrack, mesh: &ObjectMesh) -> Vec<Vec<DVec3>> {
    assert_eq!(track.segments.len(), 1, "one gap-free segment");
    track.segments[0]
        .poses
        .iter()
        .map(|pose| {
            mesh.vertices
                .iter()
                .map(|v| pose.transform_point(v.as_dvec3()))
                .collect()
        })
        .collect()
}

/// Largest vertex distance to the truth over all frames (both ways, so
/// independent of the vertex order a reader keeps), metres.
fn worst_error(got: &[Vec<DVec3>], truth: &Truth) -> f64 {
    assert_eq!(got.len(), truth.world.len(), "output frames");
    let nearest = |p: DVec3, set: &[DVec3]| {
        set.iter()
            .map(|q| (p - *q).length())
            .fold(f64::MAX, f64::min)
    };
    got.iter()
        .zip(&truth.world)
        .flat_map(|(g, t)| {
            assert_eq!(g.len(), t.len(), "vertices");
            let there = g.iter().map(|p| nearest(*p, t));
            let back = t.iter().map(|p| nearest(*p, g));
            there.chain(back).collect::<Vec<_>>()
        })
        .fold(0.0, f64::max)
}

const MESHES: [&str; 4] = [
    "box_zup.obj",
    "box_yup.obj",
    "box.glb",
    "box_zup_binary.ply",
];

fn stem(mesh: &str) -> &str {
    mesh.split('.').next().unwrap_or(mesh)
}

#[test]
fn every_mesh_file_with_a_native_object_track_lands_where_the_track_puts_it() {
    let truth = truth();
    for mesh in MESHES {
        let track = format!("track_{}.json", stem(mesh));
        let capture = load(&track, mesh, None, None);
        let err = worst_error(&world_vertices(&capture.track, &capture.mesh), &truth);
        assert!(err < 1e-3, "{mesh}: worst vertex {err:.6} m from the truth");
        assert_eq!(capture.track.segments[0].start_time_s, truth.times_s[0]);
    }
}

#[test]
fn every_mesh_file_with_a_camera_log_and_its_offset_lands_on_the_floor_where_the_object_was() {
    let truth = truth();
    for mesh in MESHES {
        let offset = format!("offset_{}.json", stem(mesh));
        let capture = load("camera_arkit.json", mesh, Some(&offset), None);
        let world = world_vertices(&capture.track, &capture.mesh);
        let err = worst_error(&world, &truth);
        assert!(err < 1e-3, "{mesh}: worst vertex {err:.6} m from the truth");
        // At rest the box stands on the floor with its true height.
        let (lo, hi) = world[0].iter().fold((f64::MAX, f64::MIN), |(lo, hi), v| {
            (lo.min(v.z), hi.max(v.z))
        });
        assert!(
            lo.abs() < 1e-3 && (hi - truth.box_height_m).abs() < 1e-3,
            "{mesh}: z {lo}..{hi}"
        );
        assert_eq!(
            capture.report.floor.method.name(),
            "object_on_floor_at_first_frame"
        );
    }
}

#[test]
fn a_forced_up_axis_changes_the_object_frame_never_the_world() {
    let truth = truth();
    for (mesh, axis) in [
        ("box_yup.obj", UpAxis::Y),
        ("box_zup.obj", UpAxis::Z),
        ("box_zup.obj", UpAxis::Y),
    ] {
        for (log, offset) in [
            (format!("track_{}.json", stem(mesh)), None),
            (
                "camera_arkit.json".to_string(),
                Some(format!("offset_{}.json", stem(mesh))),
            ),
        ] {
            let capture = load(&log, mesh, offset.as_deref(), Some(axis));
            let err = worst_error(&world_vertices(&capture.track, &capture.mesh), &truth);
            assert!(err < 1e-3, "{mesh} read {axis:?}-up with {log}: {err:.6} m");
            let report = capture.report.mesh.as_ref().unwrap();
            assert_eq!(
                (report.up_axis, report.up_axis_source),
                (axis, UpAxisSource::Given)
            );
        }
    }
}

#[test]
fn auto_reads_gltf_by_its_spec_and_judges_obj_and_ply_at_rest() {
    let expected = [
        ("box_zup.obj", UpAxis::Z, UpAxisSource::DetectedAtRest),
        ("box_yup.obj", UpAxis::Y, UpAxisSource::DetectedAtRest),
        ("box.glb", UpAxis::Y, UpAxisSource::GltfSpec),
        (
            "box_zup_binary.ply",
            UpAxis::Z,
            UpAxisSource::DetectedAtRest,
        ),
    ];
    for (mesh, axis, source) in expected {
        let capture = load(&format!("track_{}.json", stem(mesh)), mesh, None, None);
        let report = capture.report.mesh.as_ref().unwrap();
        assert_eq!(
            (report.up_axis, report.up_axis_source),
            (axis, source),
            "{mesh}"
        );
        assert_eq!(capture.report.mesh_frame, report.frame());
        // The object's own frame is z up: the box stands 0.5 m tall in it.
        let extent = report.extent_m();
        assert!((extent.z - 0.5).abs() < 1e-6, "{mesh}: extent {extent}");
        let json = capture.report.to_json();
        assert_eq!(json["mesh"]["up_axis"], axis.name(), "{mesh}");
        assert_eq!(json["mesh"]["up_axis_source"], source.name(), "{mesh}");
        assert!(capture.report.to_text().contains(&format!(
            "up +{} ({})",
            axis.name(),
            source.name()
        )));
    }
}

/// The defect this replaces: the mesh turned y-up → z-up while the track
/// stayed in the file's frame (what passing the turned mesh as if it were
/// already internal does).
#[test]
fn the_old_turned_mesh_would_lie_on_its_side() {
    let truth = truth();
    let input =
        InputFiles::from_path(&fixture("track_box_zup.json"), &ZipLimits::default()).unwrap();
    let log = parse_pose_log(&input, None).unwrap();
    let opts = options(Some(UpAxis::Y));
    let (turned, _) = load_mesh("box_zup.obj", &read("box_zup.obj"), &opts.mesh).unwrap();
    let (track, _) = build_capture(&log, &turned, MeshFrame::INTERNAL, None, &opts).unwrap();
    let world = world_vertices(&track, &turned);
    let err = worst_error(&world, &truth);
    let top = world[0].iter().map(|v| v.z).fold(f64::MIN, f64::max);
    eprintln!(
        "old behaviour, native track: worst vertex {err:.3} m, frame-0 top at z = {top:.3} m"
    );
    assert!(err > 0.3 && (top - 0.15).abs() < 1e-3, "{err} {top}");

    // A camera log with its offset and no floor: the floor went under the
    // turned mesh's lowest vertex.
    let input =
        InputFiles::from_path(&fixture("camera_arkit.json"), &ZipLimits::default()).unwrap();
    let log = parse_pose_log(&input, None).unwrap();
    let offset = parse_rig_offset(&read("offset_box_zup.json")).unwrap();
    let (track, report) =
        build_capture(&log, &turned, MeshFrame::INTERNAL, Some(&offset), &opts).unwrap();
    let err = worst_error(&world_vertices(&track, &turned), &truth);
    // The true floor is 1.2 m below the ARKit origin.
    let floor_err = (report.floor.height_m + 1.2).abs();
    eprintln!("old behaviour, camera log: worst vertex {err:.3} m, floor {floor_err:.3} m off");
    assert!(err > 0.1 && floor_err > 0.1, "{err} {floor_err}");
}

fn angle_deg(a: DVec3, b: DVec3) -> f64 {
    a.normalize()
        .dot(b.normalize())
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// The vertices' heights above the floor against the truth's, sorted (the
/// heading of a first-camera world is arbitrary, heights are not), worst
/// over all frames.
fn worst_height_error(got: &[Vec<DVec3>], truth: &Truth) -> f64 {
    assert_eq!(got.len(), truth.world.len());
    let heights = |frame: &[DVec3]| {
        let mut z: Vec<f64> = frame.iter().map(|v| v.z).collect();
        z.sort_by(f64::total_cmp);
        z
    };
    got.iter()
        .zip(&truth.world)
        .flat_map(|(g, t)| {
            heights(g)
                .into_iter()
                .zip(heights(t))
                .map(|(a, b)| (a - b).abs())
        })
        .fold(0.0, f64::max)
}

#[test]
fn record3d_takes_gravity_from_the_object_at_rest_not_the_tilted_phone() {
    let truth = truth();
    for log in ["capture.r3d", "record3d/metadata.json"] {
        let capture = load(log, "box_zup.obj", Some("offset_box_zup.json"), None);
        let gravity = &capture.report.gravity;
        let GravityMethod::ObjectAtRest {
            time_s,
            camera_disagreement_deg: Some(disagreement),
        } = gravity.method
        else {
            panic!("{log}: {:?}", gravity.method);
        };
        let up_err = angle_deg(gravity.up_source, truth.record3d_up);
        let height_err = worst_height_error(&world_vertices(&capture.track, &capture.mesh), &truth);
        eprintln!(
            "{log}: object at rest ({time_s:.2} s): up {up_err:.4}° off, heights {:.2} mm off; camera estimate {disagreement:.1}° away",
            height_err * 1e3
        );
        assert!(up_err <= 0.5, "{log}: up {up_err}°");
        assert!(height_err <= 5e-3, "{log}: height {height_err} m");
        assert_eq!(time_s, 0.0);
        assert!(
            disagreement > 3.0,
            "{log}: the 12° mount must show ({disagreement}°)"
        );
        assert!(
            capture
                .report
                .warnings
                .iter()
                .any(|w| w.contains("from the camera's image-up estimate")),
            "{log}: {:?}",
            capture.report.warnings
        );
        assert_eq!(
            capture.report.to_json()["gravity"]["method"],
            "object_at_rest"
        );
    }
}

#[test]
fn record3d_without_an_object_falls_back_to_the_camera_estimate() {
    let truth = truth();
    let input = InputFiles::from_path(&fixture("capture.r3d"), &ZipLimits::default()).unwrap();
    let log = parse_pose_log(&input, None).unwrap();
    // The mesh alone, with no offset: the object is not placed, so it cannot
    // testify; neither can an offset without a mesh (no triangles).
    let opts = options(None);
    let (mesh, report) = load_mesh("box_zup.obj", &read("box_zup.obj"), &opts.mesh).unwrap();
    let (_, camera_only) = build_capture(&log, &mesh, report.frame(), None, &opts).unwrap();
    let offset = parse_rig_offset(&read("offset_box_zup.json")).unwrap();
    let point = ObjectMesh {
        vertices: vec![glam::Vec3::ZERO],
        faces: Vec::new(),
    };
    let (_, no_mesh) =
        build_capture(&log, &point, MeshFrame::INTERNAL, Some(&offset), &opts).unwrap();
    for report in [&camera_only, &no_mesh] {
        assert_eq!(report.gravity.method.name(), "camera_up_axis_estimate");
        let up_err = angle_deg(report.gravity.up_source, truth.record3d_up);
        assert!(
            up_err > 3.0,
            "the tilted mount fools the camera estimate ({up_err}°)"
        );
    }
    // What the camera estimate did to heights before the object testified:
    // the same capture with that up forced.
    let mut forced = options(None);
    forced.up = Some(camera_only.gravity.up_source);
    let capture = load_capture(
        &input,
        "box_zup.obj",
        &read("box_zup.obj"),
        Some(&read("offset_box_zup.json")),
        &forced,
    )
    .unwrap();
    let height_err = worst_height_error(&world_vertices(&capture.track, &capture.mesh), &truth);
    eprintln!(
        "camera estimate: up {:.2}° off, heights up to {:.0} mm off",
        angle_deg(camera_only.gravity.up_source, truth.record3d_up),
        height_err * 1e3
    );
    assert!(height_err > 0.05, "{height_err}");
}
