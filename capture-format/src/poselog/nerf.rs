//! `transforms.json` as written by nerfstudio's `ns-process-data` and by
//! NeRFCapture's offline mode. Both hold `frames[].transform_matrix`, a 4×4
//! camera-to-world as nested **rows**, GL camera axes.
//!
//! - nerfstudio: the world is z up (after its own permutation), and there
//!   are no timestamps: frames are ordered by the number in `file_path` and
//!   timed at the `fps` key, or at an assumed 30 Hz with a warning.
//! - NeRFCapture: raw ARKit gravity world, a per-frame `timestamp` (uptime
//!   s); frames are appended asynchronously, so they are sorted by time.
//!   Recognised by the timestamps or its top-level depth keys.
//!
//! Intrinsics: per frame `fl_x, fl_y, cx, cy, w, h` when present, else the
//! global ones.

use serde_json::{Map, Value};

use super::layout::row_major_4x4;
use super::{CameraAxes, ParseOptions, ParsedPoseLog, PoseLogError, PoseLogFormat, Source};
use crate::clean::{CleanOptions, RawPose, RawRotation, TimeUnit, clean};
use crate::input::InputFiles;
use crate::track::{Intrinsics, SourceWorld, TrackingState};

/// The rate assumed when a file has neither timestamps nor `fps`.
const ASSUMED_FPS: f64 = 30.0;

fn intrinsics(obj: &Map<String, Value>, global: Option<Intrinsics>) -> Option<Intrinsics> {
    let get = |k: &str| obj.get(k).and_then(Value::as_f64);
    match (get("fl_x"), get("fl_y"), get("cx"), get("cy")) {
        (Some(fx), Some(fy), Some(cx), Some(cy)) => Some(Intrinsics {
            fx,
            fy,
            cx,
            cy,
            size: get("w").zip(get("h")).map(|(w, h)| (w as u32, h as u32)),
        }),
        _ => global,
    }
}

/// The last run of digits in a frame's `file_path` (`images/frame_00012.png`
/// → 12), for ordering frames without timestamps.
fn path_number(path: &str) -> Option<u64> {
    let name = path.rsplit('/').next().unwrap_or(path);
    let mut digits: Vec<char> = name
        .chars()
        .rev()
        .skip_while(|c| !c.is_ascii_digit())
        .take_while(char::is_ascii_digit)
        .collect();
    digits.reverse();
    digits.into_iter().collect::<String>().parse().ok()
}

fn matrix(file: &str, i: usize, frame: &Map<String, Value>) -> Result<Vec<f64>, PoseLogError> {
    let bad = |what: &str| PoseLogError::Schema {
        file: file.to_string(),
        line: 0,
        message: format!("frames[{i}].transform_matrix: {what}, expected 4 rows of 4 numbers"),
    };
    let rows = frame
        .get("transform_matrix")
        .ok_or_else(|| PoseLogError::MissingField {
            file: file.to_string(),
            field: format!("frames[{i}].transform_matrix"),
            expected: "4 rows of 4 numbers (camera-to-world)".to_string(),
        })?
        .as_array()
        .ok_or_else(|| bad("not an array"))?;
    if rows.len() != 4 {
        return Err(bad(&format!("{} rows", rows.len())));
    }
    let mut out = Vec::with_capacity(16);
    for row in rows {
        let row = row.as_array().ok_or_else(|| bad("a row is not an array"))?;
        if row.len() != 4 {
            return Err(bad(&format!("a row has {} numbers", row.len())));
        }
        for v in row {
            out.push(
                v.as_f64()
                    .ok_or_else(|| bad(&format!("{v} is not a number")))?,
            );
        }
    }
    Ok(out)
}

/// Parses a nerfstudio or NeRFCapture `transforms.json`.
pub(crate) fn parse(
    input: &InputFiles,
    file: &str,
    format: PoseLogFormat,
    options: &ParseOptions,
) -> Result<ParsedPoseLog, PoseLogError> {
    let bytes = super::file(input, file)?;
    let value: Value =
        serde_json::from_slice(bytes).map_err(|e| PoseLogError::from_json(file, &e))?;
    let top = value.as_object().ok_or_else(|| PoseLogError::Schema {
        file: file.to_string(),
        line: 1,
        message: "expected a JSON object with frames".to_string(),
    })?;
    let frames =
        top.get("frames")
            .and_then(Value::as_array)
            .ok_or_else(|| PoseLogError::MissingField {
                file: file.to_string(),
                field: "frames".to_string(),
                expected: "an array of frames with transform_matrix".to_string(),
            })?;
    let global = intrinsics(top, None);
    let nerfcapture = format == PoseLogFormat::NerfCapture;
    let timed = nerfcapture && frames.iter().all(|f| f.get("timestamp").is_some());
    let mut warnings = Vec::new();
    let mut order: Vec<(u64, usize)> = Vec::with_capacity(frames.len());
    let mut rows = Vec::with_capacity(frames.len());
    for (i, frame) in frames.iter().enumerate() {
        let obj = frame.as_object().ok_or_else(|| PoseLogError::Schema {
            file: file.to_string(),
            line: 0,
            message: format!("frames[{i}] is not an object"),
        })?;
        let m = matrix(file, i, obj)?;
        let (rotation, translation) = row_major_4x4(file, i, &m)?;
        let time = if timed {
            obj.get("timestamp")
                .and_then(Value::as_f64)
                .ok_or_else(|| PoseLogError::Schema {
                    file: file.to_string(),
                    line: 0,
                    message: format!("frames[{i}].timestamp is not a number"),
                })?
        } else {
            f64::NAN
        };
        let path = obj.get("file_path").and_then(Value::as_str).unwrap_or("");
        order.push((path_number(path).unwrap_or(i as u64), i));
        rows.push(RawPose {
            time,
            rotation: RawRotation::Matrix(rotation),
            translation,
            intrinsics: intrinsics(obj, global),
            tracking: TrackingState::Unknown,
            row: i,
        });
    }
    let mut time_text = "per-frame timestamp in seconds since boot".to_string();
    if !timed {
        let fps = match top.get("fps").and_then(Value::as_f64) {
            Some(fps) if fps.is_finite() && fps > 0.0 => fps,
            _ => {
                warnings.push(format!(
                    "no timestamps and no fps key: frames ordered by file_path and timed at an \
                     assumed {ASSUMED_FPS} Hz"
                ));
                ASSUMED_FPS
            }
        };
        order.sort();
        for (rank, (_, i)) in order.iter().enumerate() {
            rows[*i].time = rank as f64 / fps;
        }
        time_text = format!("no timestamps: file_path order at {fps} fps");
    }
    let (world, world_text) = if nerfcapture {
        (SourceWorld::ArkitGravity, "raw ARKit gravity world (+y up)")
    } else {
        (SourceWorld::ZUp, "nerfstudio z-up world")
    };
    let cv = super::axes_are_cv(options, CameraAxes::Gl);
    let cleaned = clean(
        rows,
        world,
        &CleanOptions {
            file: file.to_string(),
            time_unit: Some(TimeUnit::Seconds),
            camera_axes_cv: cv,
            file_order_is_time_order: false,
            first_identity_is_valid: false,
        },
    )?;
    let conventions = format!(
        "camera-to-world, transform_matrix as nested rows, {} camera axes, {world_text}, \
         {time_text}",
        if cv { "CV (caller override)" } else { "GL" }
    );
    let mut source = Source::camera(format, file, conventions);
    source.warnings = warnings;
    Ok(source.finish(cleaned))
}

#[cfg(test)]
mod tests {
    use super::path_number;

    #[test]
    fn frame_numbers_come_from_the_last_digit_run() {
        assert_eq!(path_number("images/frame_00012.png"), Some(12));
        assert_eq!(path_number("images/7"), Some(7));
        assert_eq!(path_number("a1/é12ü.jpg"), Some(12));
        assert_eq!(path_number("images/none.png"), None);
        assert_eq!(path_number("99999999999999999999999.png"), None);
    }
}
