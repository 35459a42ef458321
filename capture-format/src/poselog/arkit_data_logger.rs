//! ARKit-Data-Logger `ARKit_camera_pose.txt`: a `# Created at ...` comment,
//! then `t_ns r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz` per line,
//! space-separated with a trailing space (commas are accepted too, as the
//! app's README claims them). The block is the raw `camera.transform`
//! (camera-to-world, GL camera axes, ARKit gravity world) and the timestamp
//! is `ARFrame.timestamp` in nanoseconds of uptime.

use super::layout::rows_3x4;
use super::text::{
    TableShape, data_lines, decode, detect_delimiter, for_each_row, line_count, numbers,
};
use super::{CameraAxes, ParseOptions, ParsedPoseLog, PoseLogError, PoseLogFormat, Source};
use crate::clean::{CleanOptions, RawPose, RawRotation, TimeUnit, clean};
use crate::input::InputFiles;
use crate::track::{SourceWorld, TrackingState};

const NAMES: [&str; 13] = [
    "t_ns", "r11", "r12", "r13", "tx", "r21", "r22", "r23", "ty", "r31", "r32", "r33", "tz",
];

/// Parses an ARKit-Data-Logger camera-pose file.
pub(crate) fn parse(
    input: &InputFiles,
    file: &str,
    options: &ParseOptions,
) -> Result<ParsedPoseLog, PoseLogError> {
    let text = decode(file, super::file(input, file)?)?;
    let Some((_, first)) = data_lines(text).next() else {
        return Err(PoseLogError::NoFrames {
            file: file.to_string(),
        });
    };
    let mut warnings = Vec::new();
    let mut rows = Vec::with_capacity(line_count(text));
    let shape = TableShape {
        delimiter: detect_delimiter(first),
        skip_header: false,
        accept: &|n| n == NAMES.len(),
        expected: "13",
    };
    for_each_row(file, text, &shape, &mut warnings, |row| {
        let v = numbers(file, row.line, row.fields, 0, &NAMES)?;
        let mut block = [0.0; 12];
        block.copy_from_slice(&v[1..]);
        let (rotation, translation) = rows_3x4(&block);
        rows.push(RawPose {
            time: v[0],
            rotation: RawRotation::Matrix(rotation),
            translation,
            intrinsics: None,
            tracking: TrackingState::Unknown,
            row: row.line,
        });
        Ok(())
    })?;
    let cv = super::axes_are_cv(options, CameraAxes::Gl);
    let cleaned = clean(
        rows,
        SourceWorld::ArkitGravity,
        &CleanOptions {
            file: file.to_string(),
            time_unit: Some(TimeUnit::Nanoseconds),
            camera_axes_cv: cv,
            file_order_is_time_order: true,
            first_identity_is_valid: false,
        },
    )?;
    let conventions = format!(
        "camera-to-world, 3×4 row-major, {} camera axes, ARKit gravity world (+y up), \
         nanoseconds since boot",
        if cv { "CV (caller override)" } else { "GL" }
    );
    let mut source = Source::camera(PoseLogFormat::ArkitDataLogger, file, conventions);
    source.warnings = warnings;
    Ok(source.finish(cleaned))
}
