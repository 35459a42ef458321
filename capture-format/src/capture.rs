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

use std::ops::Range;

use glam::DVec3;

use crate::floor::{
    FloorError, GravityError, gravity_warnings, lowest_vertex_z, resolve_floor, resolve_gravity,
};
use crate::geometry::RigidPose;
use crate::input::InputFiles;
use crate::mesh::{MeshError, MeshOptions, load_mesh};
use crate::object::{ObjectMesh, ObjectTrack, SYNTHESIS_FPS, TrackSegment};
use crate::offset::{OffsetError, RigOffset, parse_rig_offset};
use crate::poselog::{ParsedPoseLog, PoseKind, PoseLogError, PoseLogFormat, parse_pose_log};
use crate::report::{CaptureReport, OffsetReport, SegmentReport};
use crate::resample::{frame_count, resample};

/// The object is reported as passing through the floor below this, metres.
const BELOW_FLOOR_TOLERANCE_M: f64 = 0.05;
/// Vertices sampled per frame for the below-floor check (a stride over the
/// mesh keeps it cheap on 250k-vertex meshes and long captures).
const FLOOR_CHECK_VERTICES: usize = 1024;

/// Options for [`build_capture`] and [`load_capture`].
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureOptions {
    /// Force a pose-log format instead of detecting it.
    pub format: Option<PoseLogFormat>,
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
    /// The object's mesh in its own frame (metres, z up).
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
/// [`build_capture`]. Mesh warnings are repeated in the report's warnings
/// with a `mesh: ` prefix.
pub fn load_capture(
    pose_input: &InputFiles,
    mesh_name: &str,
    mesh_bytes: &[u8],
    offset_json: Option<&[u8]>,
    opts: &CaptureOptions,
) -> Result<Capture, CaptureError> {
    let pose_log = parse_pose_log(pose_input, opts.format)?;
    let (mesh, mesh_report) = load_mesh(mesh_name, mesh_bytes, &opts.mesh)?;
    let offset = offset_json.map(parse_rig_offset).transpose()?;
    let (track, mut report) = build_capture(&pose_log, &mesh, offset.as_ref(), opts)?;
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
pub fn build_capture(
    pose_log: &ParsedPoseLog,
    mesh: &ObjectMesh,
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

    // 1. Object poses in the source world.
    let is_camera = pose_log.kind == PoseKind::Camera;
    let offset_used = match (is_camera, offset) {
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
    };
    let cam_from_obj = offset_used.obj_from_cam.inverse();
    let world_poses: Vec<RigidPose> = frames
        .iter()
        .map(|f| {
            if is_camera {
                f.pose.mul(&cam_from_obj)
            } else {
                f.pose
            }
        })
        .collect();

    // 2. Gravity.
    let camera_poses: Option<Vec<RigidPose>> =
        is_camera.then(|| frames.iter().map(|f| f.pose).collect());
    let gravity = resolve_gravity(
        pose_log.track.world,
        opts.up,
        pose_log.up_hint,
        camera_poses.as_deref(),
    )
    .map_err(|source| CaptureError::Gravity {
        file: file(),
        source,
    })?;
    warnings.extend(gravity_warnings(&gravity));
    let rotate = RigidPose::new(gravity.world_to_zup, DVec3::ZERO);
    let zup_poses: Vec<RigidPose> = world_poses.iter().map(|p| rotate.mul(p)).collect();

    // 3. Segments (short gaps bridged), then the floor, placed under the
    //    first frame of the first segment that will be output.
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
    let floor = resolve_floor(
        opts.floor_height,
        &pose_log.floor_heights,
        &zup_poses[first_used],
        mesh,
    )
    .map_err(|source| CaptureError::Floor {
        file: file(),
        source,
    })?;
    let floor_poses: Vec<RigidPose> = zup_poses
        .iter()
        .map(|p| RigidPose::new(p.rotation, p.translation - DVec3::Z * floor.height_m))
        .collect();

    // 4. Resample each segment.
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
    warnings.extend(below_floor_warning(mesh, &track_segments, opts.fps));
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
