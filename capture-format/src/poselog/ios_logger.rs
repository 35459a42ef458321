//! ios_logger `ARposes.txt`: `t, tx, ty, tz, qw, qx, qy, qz` per line
//! (**scalar first**), comma-separated, no header, CRLF from the app. Time is
//! UNIX seconds (boot time + `ARFrame.timestamp`); poses are
//! camera-to-world, GL camera axes, ARKit gravity world.
//!
//! `Frames.txt` beside it (`t, frameNumber, fx, fy, cx, cy`, the images'
//! times at half the pose rate) gives per-frame intrinsics; they are attached
//! to the pose with the nearest time within [`MATCH_TOLERANCE_S`].

use glam::{DQuat, DVec3};

use super::text::{Delimiter, TableShape, decode, for_each_row, line_count, numbers};
use super::{CameraAxes, ParseOptions, ParsedPoseLog, PoseLogError, PoseLogFormat, Source};
use crate::clean::{CleanOptions, RawPose, RawRotation, TimeUnit, clean};
use crate::input::InputFiles;
use crate::track::{Intrinsics, SourceWorld, TrackingState};

/// Largest time difference between a `Frames.txt` row and its pose, s.
pub const MATCH_TOLERANCE_S: f64 = 0.002;

const POSE_NAMES: [&str; 8] = ["t", "tx", "ty", "tz", "qw", "qx", "qy", "qz"];
const FRAME_NAMES: [&str; 6] = ["t", "frameNumber", "fx", "fy", "cx", "cy"];

/// Parses an ios_logger pose file (and its `Frames.txt`, when present).
pub(crate) fn parse(
    input: &InputFiles,
    file: &str,
    options: &ParseOptions,
) -> Result<ParsedPoseLog, PoseLogError> {
    let text = decode(file, super::file(input, file)?)?;
    let mut warnings = Vec::new();
    let mut rows = Vec::with_capacity(line_count(text));
    let shape = TableShape {
        delimiter: Delimiter::Comma,
        skip_header: false,
        accept: &|n| n == POSE_NAMES.len(),
        expected: "8",
    };
    for_each_row(file, text, &shape, &mut warnings, |row| {
        let v = numbers(file, row.line, row.fields, 0, &POSE_NAMES)?;
        rows.push(RawPose {
            time: v[0],
            rotation: RawRotation::Quat(DQuat::from_xyzw(v[5], v[6], v[7], v[4])),
            translation: DVec3::new(v[1], v[2], v[3]),
            intrinsics: None,
            tracking: TrackingState::Unknown,
            row: row.line,
        });
        Ok(())
    })?;
    let mut with_frames = "";
    if let Some(frames_file) = frames_file(input, file) {
        let frames = read_frames(&frames_file.path, &frames_file.bytes, &mut warnings)?;
        let unmatched = attach(&mut rows, &frames);
        if unmatched > 0 {
            warnings.push(format!(
                "{unmatched} of {} rows of {} have no pose within {} ms",
                frames.len(),
                frames_file.path,
                MATCH_TOLERANCE_S * 1e3
            ));
        }
        with_frames = "; intrinsics from Frames.txt matched by time";
    }
    let cv = super::axes_are_cv(options, CameraAxes::Gl);
    let cleaned = clean(
        rows,
        SourceWorld::ArkitGravity,
        &CleanOptions {
            file: file.to_string(),
            time_unit: Some(TimeUnit::Seconds),
            camera_axes_cv: cv,
            file_order_is_time_order: true,
            first_identity_is_valid: false,
        },
    )?;
    let conventions = format!(
        "camera-to-world, quaternion qw,qx,qy,qz (scalar first), {} camera axes, ARKit gravity \
         world (+y up), UNIX seconds{with_frames}",
        if cv { "CV (caller override)" } else { "GL" }
    );
    let mut source = Source::camera(PoseLogFormat::IosLogger, file, conventions);
    source.warnings = warnings;
    Ok(source.finish(cleaned))
}

fn frames_file<'a>(input: &'a InputFiles, poses: &str) -> Option<&'a crate::input::InputFile> {
    let dir = poses.rsplit_once('/').map_or("", |(d, _)| d);
    input
        .files
        .iter()
        .find(|f| f.dir() == dir && f.file_name().eq_ignore_ascii_case("frames.txt"))
}

/// `(time, intrinsics)` rows of a `Frames.txt`, sorted by time.
fn read_frames(
    path: &str,
    bytes: &[u8],
    warnings: &mut Vec<String>,
) -> Result<Vec<(f64, Intrinsics)>, PoseLogError> {
    let text = decode(path, bytes)?;
    let mut frames = Vec::new();
    let shape = TableShape {
        delimiter: Delimiter::Comma,
        skip_header: false,
        accept: &|n| n == FRAME_NAMES.len(),
        expected: "6",
    };
    for_each_row(path, text, &shape, warnings, |row| {
        let v = numbers(path, row.line, row.fields, 0, &FRAME_NAMES)?;
        frames.push((
            v[0],
            Intrinsics {
                fx: v[2],
                fy: v[3],
                cx: v[4],
                cy: v[5],
                size: None,
            },
        ));
        Ok(())
    })?;
    frames.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(frames)
}

/// Attaches each frame's intrinsics to the nearest pose in time; returns
/// how many frames found no pose within the tolerance.
fn attach(rows: &mut [RawPose], frames: &[(f64, Intrinsics)]) -> usize {
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.sort_by(|&a, &b| rows[a].time.total_cmp(&rows[b].time));
    let times: Vec<f64> = order.iter().map(|&i| rows[i].time).collect();
    let mut unmatched = 0;
    for (t, k) in frames {
        let at = times.partition_point(|x| x < t);
        let nearest = [at.checked_sub(1), Some(at)]
            .into_iter()
            .flatten()
            .filter(|&j| j < times.len())
            .min_by(|&a, &b| (times[a] - t).abs().total_cmp(&(times[b] - t).abs()));
        match nearest {
            Some(j) if (times[j] - t).abs() <= MATCH_TOLERANCE_S => {
                rows[order[j]].intrinsics = Some(*k);
            }
            _ => unmatched += 1,
        }
    }
    unmatched
}
