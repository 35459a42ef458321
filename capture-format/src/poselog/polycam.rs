//! Polycam raw export: one JSON per keyframe in
//! `keyframes/corrected_cameras/` (loop-closed, preferred) or
//! `keyframes/cameras/` (a flattened export may have a bare `cameras/`).
//!
//! Keys come in random order and optional keys come and go: `t_00..t_23` is
//! the row-major 3×4 camera-to-world (GL camera axes, ARKit gravity world),
//! `timestamp` is an integer in µs of uptime (the file stem when the key is
//! missing), `fx, fy, cx, cy, width, height` the intrinsics. Values at the
//! float32 maximum (3.4028235e38) are "not set" sentinels: in a pose they make
//! the frame invalid, elsewhere they are ignored. Frames are ordered by
//! timestamp numerically (not by file name, which sorts 9-digit stems wrong).

use serde_json::{Map, Value};

use super::detect::{ROOT_DIR, files_in};
use super::layout::rows_3x4;
use super::{CameraAxes, ParseOptions, ParsedPoseLog, PoseLogError, PoseLogFormat, Source};
use crate::clean::{CleanOptions, RawPose, RawRotation, TimeUnit, clean};
use crate::input::InputFiles;
use crate::track::{Intrinsics, SourceWorld, TrackingState};

/// Values at or above this are Polycam's FLT_MAX "not set" sentinel.
const SENTINEL: f64 = 3.4e38;

const POSE_KEYS: [&str; 12] = [
    "t_00", "t_01", "t_02", "t_03", "t_10", "t_11", "t_12", "t_13", "t_20", "t_21", "t_22", "t_23",
];

fn number(obj: &Map<String, Value>, key: &str) -> Option<f64> {
    obj.get(key)
        .and_then(Value::as_f64)
        .filter(|v| v.abs() < SENTINEL)
}

fn read_camera(path: &str, bytes: &[u8], row: usize) -> Result<RawPose, PoseLogError> {
    let value: Value =
        serde_json::from_slice(bytes).map_err(|e| PoseLogError::from_json(path, &e))?;
    let Value::Object(obj) = value else {
        return Err(PoseLogError::Schema {
            file: path.to_string(),
            line: 1,
            message: "expected a JSON object with t_00..t_23".to_string(),
        });
    };
    let mut block = [0.0; 12];
    for (slot, key) in block.iter_mut().zip(POSE_KEYS) {
        let Some(v) = obj.get(key) else {
            return Err(PoseLogError::MissingField {
                file: path.to_string(),
                field: key.to_string(),
                expected: "a number (row-major 3×4 camera-to-world)".to_string(),
            });
        };
        *slot = match v.as_f64() {
            Some(x) if x.abs() < SENTINEL => x,
            Some(_) => f64::NAN,
            None => {
                return Err(PoseLogError::Schema {
                    file: path.to_string(),
                    line: 0,
                    message: format!("{key} is {v}, expected a number"),
                });
            }
        };
    }
    let stem = path
        .rsplit('/')
        .next()
        .and_then(|n| n.strip_suffix(".json"))
        .and_then(|s| s.parse::<f64>().ok());
    let Some(time) = number(&obj, "timestamp").or(stem) else {
        return Err(PoseLogError::MissingField {
            file: path.to_string(),
            field: "timestamp".to_string(),
            expected: "integer microseconds (or a numeric file name)".to_string(),
        });
    };
    let intrinsics = match (
        number(&obj, "fx"),
        number(&obj, "fy"),
        number(&obj, "cx"),
        number(&obj, "cy"),
    ) {
        (Some(fx), Some(fy), Some(cx), Some(cy)) => Some(Intrinsics {
            fx,
            fy,
            cx,
            cy,
            size: number(&obj, "width")
                .zip(number(&obj, "height"))
                .map(|(w, h)| (w as u32, h as u32)),
        }),
        _ => None,
    };
    let (rotation, translation) = rows_3x4(&block);
    Ok(RawPose {
        time,
        rotation: RawRotation::Matrix(rotation),
        translation,
        intrinsics,
        tracking: TrackingState::Unknown,
        row,
    })
}

/// Parses the camera JSONs of one Polycam folder.
pub(crate) fn parse(
    input: &InputFiles,
    dir: &str,
    options: &ParseOptions,
) -> Result<ParsedPoseLog, PoseLogError> {
    // A `cameras` folder whose sibling `corrected_cameras` exists gives way
    // to it.
    let corrected = match dir.strip_suffix("cameras") {
        Some(parent) if !dir.ends_with("corrected_cameras") => {
            let path = format!("{parent}corrected_cameras");
            let exists = files_in(input, &path).next().is_some();
            exists.then_some(path)
        }
        _ => None,
    };
    let dir = corrected.as_deref().unwrap_or(dir);
    let mut rows = Vec::new();
    for (i, f) in files_in(input, dir)
        .filter(|f| f.path.ends_with(".json"))
        .enumerate()
    {
        rows.push(read_camera(&f.path, &f.bytes, i)?);
    }
    let label = if dir == ROOT_DIR { "." } else { dir };
    let cv = super::axes_are_cv(options, CameraAxes::Gl);
    let cleaned = clean(
        rows,
        SourceWorld::ArkitGravity,
        &CleanOptions {
            file: label.to_string(),
            time_unit: Some(TimeUnit::Microseconds),
            camera_axes_cv: cv,
            file_order_is_time_order: false,
            first_identity_is_valid: false,
        },
    )?;
    let conventions = format!(
        "camera-to-world, t_00..t_23 row-major 3×4{}, {} camera axes, ARKit gravity world (+y \
         up), microseconds since boot",
        if dir.ends_with("corrected_cameras") {
            " (loop-closed corrected poses)"
        } else {
            ""
        },
        if cv { "CV (caller override)" } else { "GL" }
    );
    Ok(Source::camera(PoseLogFormat::PolycamRaw, label, conventions).finish(cleaned))
}
