//! Camera poses + mesh + rig offset → the object's motion in the internal
//! frame: the crate's last stage, and its main entry points
//! ([`load_capture`], [`build_capture`]).
//!
//! Steps, in order (arkit spec §14-15):
//! 1. object poses in the source world, `T_W_O(t) = T_W_C(t) · inv(T_O_C)`
//!    (skipped when the log already holds object poses);
//! 2. gravity: rotate the world so up is +z ([`crate::floor::resolve_gravity`]);
//! 3. floor: shift so the floor is z = 0 ([`crate::floor::resolve_floor`]);
//! 4. each gap-free segment resampled to [`CaptureOptions::fps`]; segments
//!    that leave fewer than 2 frames are dropped with a warning.
//!
//! Gaps: the parser splits a log at every interval over 1.5× the median, so
//! one frame ARKit dropped (a 33 ms step in a 60 Hz log) already splits it.
//! Gaps no longer than [`CaptureOptions::max_bridged_gap_s`] (default 0.1 s,
//! three output frames) with no tracking loss inside are bridged by
//! interpolation and counted in the report; longer gaps, and any gap with
//! tracking loss, are never interpolated across. Set it to 0 to bridge none.
//!
//! Interpolation happens on object poses (not camera poses) so that an
//! object moving at constant velocity is reproduced exactly. Output times
//! start at each segment's first source frame and step by `1 / fps`.

use std::borrow::Cow;
use std::ops::Range;

use glam::DVec3;

use crate::floor::{
    FloorError, Gravity, GravityError, GravityEvidence, GravityMethod, ObjectUp,
    camera_up_estimate, gravity_warnings, lowest_vertex_z, resolve_floor, resolve_gravity,
};
use crate::geometry::RigidPose;
use crate::input::InputFiles;
use crate::mesh::{MeshError, MeshFrame, MeshOptions, UpAxis, UpAxisSource, load_mesh};
use crate::object::{ObjectMesh, ObjectTrack, SYNTHESIS_FPS, TrackSegment};
use crate::offset::{OffsetError, RigOffset, parse_rig_offset};
use crate::poselog::{
    CameraAxes, ParseOptions, ParsedPoseLog, PoseKind, PoseLogError, PoseLogFormat,
    parse_pose_log_with,
};
use crate::report::{CaptureReport, OffsetReport, SegmentReport};
use crate::resample::{frame_count, resample};

/// The object is reported as passing through the floor below this, metres.
const BELOW_FLOOR_TOLERANCE_M: f64 = 0.05;
/// Vertices sampled per frame for the below-floor check (a stride over the
/// mesh keeps it cheap on 250k-vertex meshes and long captures).
const FLOOR_CHECK_VERTICES: usize = 1024;
/// The object counts as resting where it stays this long within
/// [`REST_MAX_TRANSLATION_M`] and [`REST_MAX_ROTATION_RAD`], seconds.
const REST_WINDOW_S: f64 = 0.3;
const REST_MAX_TRANSLATION_M: f64 = 0.01;
const REST_MAX_ROTATION_RAD: f64 = 0.0175;

/// Options for [`build_capture`] and [`load_capture`].
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureOptions {
    /// Force a pose-log format instead of detecting it.
    pub format: Option<PoseLogFormat>,
    /// Force the pose log's camera-axis convention instead of the one its
    /// format documents or its data show (an old 7-column Stray log).
    pub camera_axes: Option<CameraAxes>,
    /// Up direction in the pose log's world; overrides the world's own.
    pub up: Option<DVec3>,
    /// Floor height along up in the pose log's world, metres.
    pub floor_height: Option<f64>,
    /// Longest capture accepted, seconds (default 1800).
    pub max_duration_s: f64,
    /// How to read the mesh.
    pub mesh: MeshOptions,
    /// Output frame rate (default [`SYNTHESIS_FPS`], 30).
    pub fps: f64,
    /// Longest gap between parser segments that is interpolated across when
    /// no tracking was lost in it, seconds (default 0.1; 0 bridges none).
    pub max_bridged_gap_s: f64,
}

impl Default for CaptureOptions {
    fn default() -> Self {
        Self {
            format: None,
            camera_axes: None,
            up: None,
            floor_height: None,
            max_duration_s: 1800.0,
            mesh: MeshOptions::default(),
            fps: SYNTHESIS_FPS,
            max_bridged_gap_s: 0.1,
        }
    }
}

/// A loaded capture: the object's track, its mesh and what was decided.
#[derive(Debug, Clone)]
pub struct Capture {
    /// Object-to-world poses in the internal frame at [`CaptureOptions::fps`].
    pub track: ObjectTrack,
    /// The object's mesh in its own frame (metres, z up), re-expressed from
    /// its file as [`CaptureReport::mesh_frame`] says.
    pub mesh: ObjectMesh,
    /// What was detected, assumed and dropped.
    pub report: CaptureReport,
}

/// Why a capture could not be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CaptureError {
    /// The pose log could not be parsed.
    #[error(transparent)]
    PoseLog(#[from] PoseLogError),
    /// The mesh could not be loaded.
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// The rig offset could not be read.
    #[error(transparent)]
    Offset(#[from] OffsetError),
    /// No up direction could be found.
    #[error("{file}: {source}")]
    Gravity {
        /// The pose log.
        file: String,
        /// Why.
        source: GravityError,
    },
    /// No floor height could be found.
    #[error("{file}: {source}")]
    Floor {
        /// The pose log.
        file: String,
        /// Why.
        source: FloorError,
    },
    /// An option is out of range.
    #[error("option `{field}` is {value}: {expected}")]
    InvalidOption {
        /// The option's field name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// The pose log kept no frames.
    #[error("{file}: no usable poses")]
    NoFrames {
        /// The pose log.
        file: String,
    },
    /// The capture is longer than [`CaptureOptions::max_duration_s`].
    #[error("{file}: capture lasts {duration_s:.1} s, more than the limit of {max_s:.0} s")]
    TooLong {
        /// The pose log.
        file: String,
        /// Its duration.
        duration_s: f64,
        /// The limit.
        max_s: f64,
    },
    /// A segment of the parsed log names frames that do not exist.
    #[error("{file}: segment {index} spans frames {start}..{end} but the track has {frames}")]
    InvalidSegment {
        /// The pose log.
        file: String,
        /// Which segment.
        index: usize,
        /// Its first frame.
        start: usize,
        /// One past its last frame.
        end: usize,
        /// Frames in the track.
        frames: usize,
    },
    /// Every segment was too short to resample.
    #[error(
        "{file}: no segment has 2 or more frames at {fps} fps ({segments} segments, all too short)"
    )]
    NoUsableSegment {
        /// The pose log.
        file: String,
        /// Segments found.
        segments: usize,
        /// The output rate.
        fps: f64,
    },
}

/// Reads a pose log, a mesh and an optional rig offset file, then runs
/// [`build_capture`] and re-expresses the mesh in the frame it decided.
/// Mesh warnings are repeated in the report's warnings with a `mesh: `
/// prefix.
pub fn load_capture(
    pose_input: &InputFiles,
    mesh_name: &str,
    mesh_bytes: &[u8],
    offset_json: Option<&[u8]>,
    opts: &CaptureOptions,
) -> Result<Capture, CaptureError> {
    let parse = ParseOptions {
        format: opts.format,
        camera_axes: opts.camera_axes,
    };
    let pose_log = parse_pose_log_with(pose_input, &parse)?;
    let (mut mesh, mut mesh_report) = load_mesh(mesh_name, mesh_bytes, &opts.mesh)?;
    let offset = offset_json.map(parse_rig_offset).transpose()?;
    let (track, mut report) =
        build_capture(&pose_log, &mesh, mesh_report.frame(), offset.as_ref(), opts)?;
    if report.mesh_frame != mesh_report.frame() {
        mesh_report
            .up_axis
            .reexpress(report.mesh_frame.up_axis, &mut mesh.vertices);
        mesh_report.reexpress(&mesh, report.mesh_frame);
    }
    report
        .warnings
        .extend(mesh_report.warnings.iter().map(|w| format!("mesh: {w}")));
    report.mesh = Some(mesh_report);
    Ok(Capture {
        track,
        mesh,
        report,
    })
}

fn check_options(opts: &CaptureOptions) -> Result<(), CaptureError> {
    if !(opts.fps.is_finite() && opts.fps > 0.0 && opts.fps <= 1000.0) {
        return Err(CaptureError::InvalidOption {
            field: "fps",
            value: opts.fps,
            expected: "a rate in (0, 1000] frames per second",
        });
    }
    if !(opts.max_bridged_gap_s.is_finite() && opts.max_bridged_gap_s >= 0.0) {
        return Err(CaptureError::InvalidOption {
            field: "max_bridged_gap_s",
            value: opts.max_bridged_gap_s,
            expected: "zero or a positive number of seconds",
        });
    }
    if opts.max_duration_s.is_nan() || opts.max_duration_s <= 0.0 {
        return Err(CaptureError::InvalidOption {
            field: "max_duration_s",
            value: opts.max_duration_s,
            expected: "a positive number of seconds",
        });
    }
    Ok(())
}

/// Turns a parsed pose log into the object's track in the internal frame
/// (metres, z up, floor at z = 0, `opts.fps`), with a report of every
/// decision. `offset` is `T_obj_cam`; without one the documented default
/// ([`RigOffset::assumed_default`]) is used and the report's first warning
/// starts with `NO RIG OFFSET GIVEN`. Object-pose logs skip the offset.
///
/// `mesh` is in the internal object frame, re-expressed from its file as
/// `mesh_frame` says ([`MeshFrame::INTERNAL`] for a mesh built in code). The
/// offset and a native object track refer to the file's frame, so the poses
/// are carried over: `T_W_O = T_W_file · R_obj_file⁻¹`, and the world
/// geometry is the file's whatever the up axis. An assumed up axis is
/// checked against the object at rest; the report's `mesh_frame` says which
/// was used (re-express the mesh with it, as [`load_capture`] does).
pub fn build_capture(
    pose_log: &ParsedPoseLog,
    mesh: &ObjectMesh,
    mesh_frame: MeshFrame,
    offset: Option<&RigOffset>,
    opts: &CaptureOptions,
) -> Result<(ObjectTrack, CaptureReport), CaptureError> {
    check_options(opts)?;
    let file = || pose_log.source_file.clone();
    let frames = &pose_log.track.frames;
    let (Some(first), Some(last)) = (frames.first(), frames.last()) else {
        return Err(CaptureError::NoFrames { file: file() });
    };
    let duration_s = last.time_s - first.time_s;
    if duration_s > opts.max_duration_s {
        return Err(CaptureError::TooLong {
            file: file(),
            duration_s,
            max_s: opts.max_duration_s,
        });
    }
    let mut warnings = Vec::new();

    // 1. Object poses in the source world, in the mesh file's frame.
    let is_camera = pose_log.kind == PoseKind::Camera;
    let offset_used = offset_to_use(is_camera, offset, &mut warnings);
    let cam_from_obj = offset_used.obj_from_cam.inverse();
    let file_poses: Vec<RigidPose> = frames
        .iter()
        .map(|f| {
            if is_camera {
                f.pose.mul(&cam_from_obj)
            } else {
                f.pose
            }
        })
        .collect();

    // 2. Segments (short gaps bridged); the first one that will be output
    //    holds the frames the floor and the object's rest are taken from.
    let times: Vec<f64> = frames.iter().map(|f| f.time_s).collect();
    let segments = bridge_short_gaps(
        &checked_segments(pose_log)?,
        &times,
        &pose_log.tracking_loss,
        opts.max_bridged_gap_s,
    );
    let is_usable = |range: &Range<usize>| {
        range.len() >= 2 && frame_count(times[range.start], times[range.end - 1], opts.fps) >= 2
    };
    let first_used = segments
        .iter()
        .find(|(range, _)| is_usable(range))
        .map_or(0, |(range, _)| range.start);

    // 3. Gravity, with the object's testimony when it is placed by a real
    //    offset (or object poses) and has a real mesh; then the mesh frame.
    let object_placed = (!is_camera || offset.is_some()) && !mesh.faces.is_empty();
    let still = object_placed
        .then(|| rest_frame(&times, &file_poses, first_used))
        .flatten();
    let rest = object_placed.then(|| still.unwrap_or(first_used));
    let camera_poses: Option<Vec<RigidPose>> =
        is_camera.then(|| frames.iter().map(|f| f.pose).collect());
    let gravity_for = |frame: MeshFrame| {
        let object = rest.map(|k| ObjectUp {
            up: file_poses[k].rotation * file_up_vector(frame.up_axis),
            time_s: times[k],
        });
        let evidence = GravityEvidence {
            given: opts.up,
            hint: pose_log.up_hint,
            object,
            camera_poses: camera_poses.as_deref(),
        };
        resolve_gravity(pose_log.track.world, &evidence).map_err(|source| CaptureError::Gravity {
            file: file(),
            source,
        })
    };
    let mut gravity = gravity_for(mesh_frame)?;
    let mut frame_used = mesh_frame;
    if let Some(k) = rest.filter(|_| mesh_frame.source == UpAxisSource::Assumed) {
        let reference = reference_up(&gravity, camera_poses.as_deref());
        match reference.map(|up| detect_up_axis(&file_poses[k], up)) {
            Some(Some(axis)) => {
                frame_used = MeshFrame {
                    up_axis: axis,
                    source: UpAxisSource::DetectedAtRest,
                };
                if axis != mesh_frame.up_axis {
                    gravity = gravity_for(frame_used)?;
                }
            }
            Some(None) => warnings.push(format!(
                "neither the mesh's +y nor its +z axis points up while the object rests at {:.2} s: kept +{} up (it does not change where the object is, only its own frame); pass mesh_up if the object was lying down",
                times[k],
                mesh_frame.up_axis.name()
            )),
            None => {}
        }
    }
    if still.is_none() && matches!(gravity.method, GravityMethod::ObjectAtRest { .. }) {
        warnings.push(format!(
            "the object never stays still for {REST_WINDOW_S} s: up is taken from it at its first frame, {:.2} s, as the floor is",
            times[first_used]
        ));
    }
    warnings.extend(gravity_warnings(&gravity));
    let mesh = reexpressed(mesh, mesh_frame.up_axis, frame_used.up_axis);
    let obj_from_file = RigidPose::new(frame_used.up_axis.object_from_file(), DVec3::ZERO);
    let rotate = RigidPose::new(gravity.world_to_zup, DVec3::ZERO);
    let zup_poses: Vec<RigidPose> = file_poses
        .iter()
        .map(|p| rotate.mul(&carried(p, &obj_from_file, frame_used)))
        .collect();

    // 4. The floor, placed under the first frame that will be output.
    let floor = resolve_floor(
        opts.floor_height,
        &pose_log.floor_heights,
        &zup_poses[first_used],
        &mesh,
    )
    .map_err(|source| CaptureError::Floor {
        file: file(),
        source,
    })?;
    let floor_poses: Vec<RigidPose> = zup_poses
        .iter()
        .map(|p| RigidPose::new(p.rotation, p.translation - DVec3::Z * floor.height_m))
        .collect();

    // 5. Resample each segment.
    let bridged_total: usize = segments.iter().map(|(_, n)| n).sum();
    if bridged_total > 0 {
        warnings.push(format!(
            "interpolated across {bridged_total} short gaps (at most {} s each, no tracking loss; usually frames ARKit dropped)",
            opts.max_bridged_gap_s
        ));
    }
    if pose_log.native_rate_hz < opts.fps / 2.0 {
        warnings.push(format!(
            "the pose log runs at {:.1} Hz, far below the output {} fps: the motion between samples is interpolated, not measured",
            pose_log.native_rate_hz, opts.fps
        ));
    }
    let mut track_segments = Vec::new();
    let mut segment_reports = Vec::new();
    for (range, bridged_gaps) in &segments {
        let bridged_gaps = *bridged_gaps;
        let start_time_s = times[range.start];
        let end_time_s = times[range.end - 1];
        if !is_usable(range) {
            warnings.push(format!(
                "dropped a segment at {start_time_s:.3} s: {} source frames over {:.3} s give fewer than 2 frames at {} fps",
                range.len(),
                end_time_s - start_time_s,
                opts.fps
            ));
            continue;
        }
        let poses = resample(&times[range.clone()], &floor_poses[range.clone()], opts.fps);
        segment_reports.push(SegmentReport {
            start_time_s,
            duration_s: (poses.len() - 1) as f64 / opts.fps,
            source_frames: range.len(),
            frames: poses.len(),
            bridged_gaps,
        });
        track_segments.push(TrackSegment {
            start_time_s,
            poses,
        });
    }
    if track_segments.is_empty() {
        return Err(CaptureError::NoUsableSegment {
            file: file(),
            segments: segments.len(),
            fps: opts.fps,
        });
    }
    warnings.extend(below_floor_warning(&mesh, &track_segments, opts.fps));
    warnings.extend(pose_log.warnings.iter().cloned());

    let report = CaptureReport {
        format: pose_log.format,
        pose_kind: pose_log.kind,
        conventions: pose_log.conventions.clone(),
        source_file: pose_log.source_file.clone(),
        time_unit: pose_log.time_unit,
        rows_read: pose_log.rows_read,
        frames_kept: pose_log.frames_kept,
        dropped: pose_log.dropped.clone(),
        duration_s,
        rate_hz: pose_log.native_rate_hz,
        gaps: pose_log.gaps.clone(),
        tracking_loss: pose_log.tracking_loss.clone(),
        segments: segment_reports,
        gravity,
        floor,
        offset: OffsetReport {
            applied: is_camera,
            source: offset_used.source,
            obj_from_cam: offset_used.obj_from_cam,
            mesh: offset_used.mesh.clone(),
        },
        mesh_frame: frame_used,
        mesh: None,
        fps: opts.fps,
        warnings,
    };
    Ok((
        ObjectTrack {
            fps: opts.fps,
            segments: track_segments,
        },
        report,
    ))
}

/// The offset given, the documented default (with the warning every user
/// must see), or the identity for logs that already hold object poses.
fn offset_to_use(
    is_camera: bool,
    offset: Option<&RigOffset>,
    warnings: &mut Vec<String>,
) -> RigOffset {
    match (is_camera, offset) {
        (true, Some(offset)) => offset.clone(),
        (true, None) => {
            warnings.push(
                "NO RIG OFFSET GIVEN: assumed the phone camera sits at the object origin with its axes along the object axes (T_obj_cam = identity); the object track is the camera track and is wrong unless the mesh was made in the phone's frame. Measure or calibrate the offset (docs/capturing.md)".to_string(),
            );
            RigOffset::assumed_default()
        }
        (false, given) => {
            if given.is_some() {
                warnings.push(
                    "rig offset ignored: the pose log already holds object poses".to_string(),
                );
            }
            RigOffset {
                obj_from_cam: RigidPose::IDENTITY,
                ..RigOffset::assumed_default()
            }
        }
    }
}

/// `T_W_file · R_obj_file⁻¹`; untouched for a z-up file, so those tracks stay
/// bit for bit what they were.
fn carried(file_pose: &RigidPose, obj_from_file: &RigidPose, frame: MeshFrame) -> RigidPose {
    match frame.up_axis {
        UpAxis::Z => *file_pose,
        UpAxis::Y => file_pose.mul(&obj_from_file.inverse()),
    }
}

/// The file axis that `axis` names, in file coordinates.
fn file_up_vector(axis: UpAxis) -> DVec3 {
    match axis {
        UpAxis::Y => DVec3::Y,
        UpAxis::Z => DVec3::Z,
    }
}

/// The mesh re-expressed from the `from` to the `to` reading of its file.
fn reexpressed(mesh: &ObjectMesh, from: UpAxis, to: UpAxis) -> Cow<'_, ObjectMesh> {
    if from == to {
        return Cow::Borrowed(mesh);
    }
    let mut moved = mesh.clone();
    from.reexpress(to, &mut moved.vertices);
    Cow::Owned(moved)
}

/// Up in the source world that the mesh's axes are judged against: the
/// decided gravity, unless it came from the object itself (circular), in
/// which case the cameras' own estimate.
fn reference_up(gravity: &Gravity, camera_poses: Option<&[RigidPose]>) -> Option<DVec3> {
    match gravity.method {
        GravityMethod::ObjectAtRest { .. } => camera_poses.and_then(camera_up_estimate),
        _ => Some(gravity.up_source),
    }
}

/// Which of the file's +y and +z axes points up (within 45°) at rest.
fn detect_up_axis(rest_pose: &RigidPose, up: DVec3) -> Option<UpAxis> {
    let lean = |axis: UpAxis| (rest_pose.rotation * file_up_vector(axis)).dot(up);
    let (y, z) = (lean(UpAxis::Y), lean(UpAxis::Z));
    let (axis, cos) = if z > y {
        (UpAxis::Z, z)
    } else {
        (UpAxis::Y, y)
    };
    (cos >= std::f64::consts::FRAC_1_SQRT_2).then_some(axis)
}

/// The frame the object rests in: the first frame from `first` on where it
/// stays still for [`REST_WINDOW_S`] (usually `first` itself: captures start
/// with the object standing); `None` when it never does.
fn rest_frame(times: &[f64], poses: &[RigidPose], first: usize) -> Option<usize> {
    let still_from = |start: usize| {
        let origin = &poses[start];
        let mut end = start;
        for k in start..poses.len() {
            if times[k] - times[start] > REST_WINDOW_S {
                break;
            }
            let moved = (poses[k].translation - origin.translation).length();
            let turned = poses[k].rotation.angle_between(origin.rotation);
            if moved > REST_MAX_TRANSLATION_M || turned > REST_MAX_ROTATION_RAD {
                return false;
            }
            end = k;
        }
        times[end] - times[start] >= REST_WINDOW_S * 0.99
    };
    (first..poses.len()).find(|&k| still_from(k))
}

/// The parsed log's segments, or the whole track as one when it has none;
/// every range checked against the track.
fn checked_segments(pose_log: &ParsedPoseLog) -> Result<Vec<Range<usize>>, CaptureError> {
    let frames = pose_log.track.frames.len();
    if pose_log.segments.is_empty() {
        let whole: Range<usize> = 0..frames;
        return Ok(vec![whole]);
    }
    for (index, range) in pose_log.segments.iter().enumerate() {
        if range.start >= range.end || range.end > frames {
            return Err(CaptureError::InvalidSegment {
                file: pose_log.source_file.clone(),
                index,
                start: range.start,
                end: range.end,
                frames,
            });
        }
    }
    Ok(pose_log.segments.clone())
}

/// Merges neighbouring segments whose gap is at most `max_gap_s` and holds
/// no tracking loss; returns each merged range with how many gaps it bridged.
fn bridge_short_gaps(
    segments: &[Range<usize>],
    times: &[f64],
    tracking_loss: &[(f64, f64)],
    max_gap_s: f64,
) -> Vec<(Range<usize>, usize)> {
    let mut merged: Vec<(Range<usize>, usize)> = Vec::new();
    for range in segments {
        if let Some((last, bridged)) = merged.last_mut() {
            let (gap_start, gap_end) = (times[last.end - 1], times[range.start]);
            let lost = tracking_loss
                .iter()
                .any(|&(a, b)| a <= gap_end && b >= gap_start);
            if last.end == range.start && gap_end - gap_start <= max_gap_s && !lost {
                last.end = range.end;
                *bridged += 1;
                continue;
            }
        }
        merged.push((range.clone(), 0));
    }
    merged
}

/// A warning when the object sinks more than the tolerance below the floor.
fn below_floor_warning(mesh: &ObjectMesh, segments: &[TrackSegment], fps: f64) -> Option<String> {
    let stride = (mesh.vertices.len() / FLOOR_CHECK_VERTICES).max(1);
    let sample = ObjectMesh {
        vertices: mesh.vertices.iter().step_by(stride).copied().collect(),
        faces: Vec::new(),
    };
    let (lowest, time_s) = segments
        .iter()
        .flat_map(|s| {
            s.poses
                .iter()
                .enumerate()
                .map(move |(k, p)| (p, s.start_time_s + k as f64 / fps))
        })
        .filter_map(|(p, t)| lowest_vertex_z(&sample, p).map(|z| (z, t)))
        .min_by(|a, b| a.0.total_cmp(&b.0))?;
    (lowest < -BELOW_FLOOR_TOLERANCE_M).then(|| {
        format!(
            "the object reaches {:.3} m below the floor at {time_s:.2} s: the floor height, up direction or rig offset is probably wrong",
            -lowest
        )
    })
}
