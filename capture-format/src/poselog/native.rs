//! Our versioned native pose log, as one JSON document or as JSON Lines
//! (format described in the [`crate::poselog`] module docs; JSON Schema in
//! `capture-format/schemas/native-pose-log.schema.json`).
//!
//! The serde types here are the file schema (version 1), kept apart from the
//! domain types they are converted into.

use std::collections::BTreeMap;

use glam::{DQuat, DVec3};
use serde::Deserialize;
use serde::de::IgnoredAny;
use serde_json::Value;

use super::layout::row_major_4x4;
use super::text::{data_lines, decode};
use super::{PoseKind, PoseLogError, PoseLogFormat, Source};
use crate::clean::{CleanOptions, RawPose, RawRotation, TimeUnit, clean};
use crate::input::InputFiles;
use crate::track::{Intrinsics, SourceWorld, TrackingState};

/// The value of the `format` key.
pub const FORMAT_ID: &str = "omomo-pose-log";

/// The schema version this reader supports.
pub const VERSION: u32 = 1;

/// Keys every native document must have (JSON Lines: all but `frames` in
/// the header line).
pub const REQUIRED_KEYS: [&str; 4] = ["format", "version", "kind", "frames"];

/// Keys every frame must have (plus `transform`, or `position` and
/// `orientation`).
pub const REQUIRED_FRAME_KEYS: [&str; 1] = ["timestamp"];

#[derive(Debug, Deserialize)]
#[serde(rename_all = "snake_case")]
enum KindV1 {
    Camera,
    Object,
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "snake_case")]
enum AxesV1 {
    Gl,
    Cv,
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "snake_case")]
enum WorldV1 {
    Arkit,
    Zup,
}

#[derive(Debug, Deserialize)]
enum TimeUnitV1 {
    #[serde(rename = "s")]
    S,
    #[serde(rename = "ms")]
    Ms,
    #[serde(rename = "us")]
    Us,
    #[serde(rename = "ns")]
    Ns,
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "snake_case")]
enum TrackingV1 {
    Normal,
    Limited,
    NotAvailable,
}

#[derive(Debug, Deserialize)]
struct FloorPlaneV1 {
    height: f64,
}

#[derive(Debug, Deserialize)]
struct IntrinsicsV1 {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    width: Option<u32>,
    height: Option<u32>,
}

#[derive(Debug, Deserialize)]
struct FrameV1 {
    timestamp: f64,
    transform: Option<Vec<f64>>,
    position: Option<[f64; 3]>,
    orientation: Option<[f64; 4]>,
    intrinsics: Option<IntrinsicsV1>,
    tracking_state: Option<TrackingV1>,
}

/// The document (JSON) or the header line (JSON Lines, where `frames` is
/// absent and the frames follow one per line).
#[derive(Debug, Deserialize)]
struct HeaderV1 {
    format: String,
    version: u32,
    kind: KindV1,
    time_unit: Option<TimeUnitV1>,
    camera_axes: Option<AxesV1>,
    world: Option<WorldV1>,
    #[serde(default)]
    floor_planes: Vec<FloorPlaneV1>,
    frames: Option<Vec<FrameV1>>,
}

/// Every top-level key version 1 defines.
const KNOWN_KEYS: [&str; 8] = [
    "format",
    "version",
    "kind",
    "time_unit",
    "camera_axes",
    "world",
    "floor_planes",
    "frames",
];

/// Top-level keys version 1 does not define (values skipped unbuilt).
fn unknown_keys(json: &[u8]) -> Vec<String> {
    serde_json::from_slice::<BTreeMap<String, IgnoredAny>>(json)
        .map(|keys| {
            keys.into_keys()
                .filter(|k| !KNOWN_KEYS.contains(&k.as_str()))
                .collect()
        })
        .unwrap_or_default()
}

fn check_header(file: &str, header: &HeaderV1) -> Result<(), PoseLogError> {
    if header.format != FORMAT_ID {
        return Err(PoseLogError::Schema {
            file: file.to_string(),
            line: 1,
            message: format!("format is {:?}, expected {FORMAT_ID:?}", header.format),
        });
    }
    if header.version != VERSION {
        return Err(PoseLogError::Schema {
            file: file.to_string(),
            line: 1,
            message: format!(
                "version {} is not supported; this reader reads version {VERSION}",
                header.version
            ),
        });
    }
    if matches!(header.kind, KindV1::Object) && matches!(header.camera_axes, Some(AxesV1::Cv)) {
        return Err(PoseLogError::Schema {
            file: file.to_string(),
            line: 1,
            message: "camera_axes \"cv\" with kind \"object\": object poses have no camera axes"
                .to_string(),
        });
    }
    Ok(())
}

fn raw_pose(file: &str, row: usize, frame: FrameV1) -> Result<RawPose, PoseLogError> {
    let (rotation, translation) = match (frame.transform, frame.position, frame.orientation) {
        (Some(m), None, None) => {
            let (r, t) = row_major_4x4(file, row, &m)?;
            (RawRotation::Matrix(r), t)
        }
        (None, Some(p), Some(q)) => (
            RawRotation::Quat(DQuat::from_xyzw(q[0], q[1], q[2], q[3])),
            DVec3::from_array(p),
        ),
        _ => {
            return Err(PoseLogError::MissingField {
                file: file.to_string(),
                field: format!("frames[{row}].transform"),
                expected: "either transform (16 numbers) or position and orientation".to_string(),
            });
        }
    };
    Ok(RawPose {
        time: frame.timestamp,
        rotation,
        translation,
        intrinsics: frame.intrinsics.map(|k| Intrinsics {
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            size: k.width.zip(k.height),
        }),
        tracking: match frame.tracking_state {
            None => TrackingState::Unknown,
            Some(TrackingV1::Normal) => TrackingState::Normal,
            Some(TrackingV1::Limited) => TrackingState::Limited,
            Some(TrackingV1::NotAvailable) => TrackingState::NotAvailable,
        },
        row,
    })
}

/// Parses a native JSON or JSON Lines log.
pub(crate) fn parse(
    input: &InputFiles,
    file: &str,
    format: PoseLogFormat,
    options: &super::ParseOptions,
) -> Result<super::ParsedPoseLog, PoseLogError> {
    let bytes = super::file(input, file)?;
    let (header, rows, unknown) = match format {
        PoseLogFormat::NativeJsonLines => read_json_lines(file, bytes)?,
        _ => read_document(file, bytes)?,
    };
    check_header(file, &header)?;
    let warnings: Vec<String> = unknown
        .iter()
        .map(|k| format!("unknown key {k:?} ignored"))
        .collect();
    let kind = match header.kind {
        KindV1::Camera => PoseKind::Camera,
        KindV1::Object => PoseKind::Object,
    };
    let cv = match options.camera_axes {
        Some(axes) => kind == PoseKind::Camera && axes == super::CameraAxes::Cv,
        None => matches!(header.camera_axes, Some(AxesV1::Cv)),
    };
    let (world, world_text) = match header.world {
        None | Some(WorldV1::Arkit) => (SourceWorld::ArkitGravity, "ARKit gravity world (+y up)"),
        Some(WorldV1::Zup) => (SourceWorld::ZUp, "z-up world"),
    };
    let time_unit = header.time_unit.map(|u| match u {
        TimeUnitV1::S => TimeUnit::Seconds,
        TimeUnitV1::Ms => TimeUnit::Milliseconds,
        TimeUnitV1::Us => TimeUnit::Microseconds,
        TimeUnitV1::Ns => TimeUnit::Nanoseconds,
    });
    let cleaned = clean(
        rows,
        world,
        &CleanOptions {
            file: file.to_string(),
            time_unit,
            camera_axes_cv: cv,
            file_order_is_time_order: true,
            first_identity_is_valid: false,
        },
    )?;
    let pose_text = match kind {
        PoseKind::Camera if cv => "camera-to-world, CV camera axes converted to GL",
        PoseKind::Camera => "camera-to-world, GL camera axes",
        PoseKind::Object => "object-to-world (no camera axes)",
    };
    let conventions = format!(
        "{pose_text}, {world_text}, 4×4 row-major or quaternion xyzw, {}",
        time_unit.map_or("time unit inferred".to_string(), |u| format!(
            "timestamps in {}",
            u.name()
        ))
    );
    let mut source = Source::camera(format, file, conventions);
    source.kind = kind;
    source.floor_heights = header.floor_planes.iter().map(|p| p.height).collect();
    source.warnings = warnings;
    Ok(source.finish(cleaned))
}

type Read = (HeaderV1, Vec<RawPose>, Vec<String>);

fn read_document(file: &str, bytes: &[u8]) -> Result<Read, PoseLogError> {
    // Fast path: straight into the schema types. On failure, the slower
    // generic pass below finds which frame is wrong.
    let mut header: HeaderV1 =
        serde_json::from_slice(bytes).map_err(|e| locate_error(file, bytes, &e))?;
    let Some(frames) = header.frames.take() else {
        return Err(PoseLogError::MissingField {
            file: file.to_string(),
            field: "frames".to_string(),
            expected: "an array of frame objects".to_string(),
        });
    };
    let rows = frames
        .into_iter()
        .enumerate()
        .map(|(i, f)| raw_pose(file, i, f))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((header, rows, unknown_keys(bytes)))
}

/// The error of a document that failed the typed parse, naming the frame
/// (`frames[3].timestamp`) where it can.
fn locate_error(file: &str, bytes: &[u8], fast: &serde_json::Error) -> PoseLogError {
    let fallback = || PoseLogError::from_json(file, fast);
    let Ok(mut value) = serde_json::from_slice::<Value>(bytes) else {
        return fallback();
    };
    let Some(frames) = value.as_object_mut().and_then(|o| o.remove("frames")) else {
        return fallback();
    };
    if let Err(e) = serde_json::from_value::<HeaderV1>(value) {
        return PoseLogError::from_json(file, &e);
    }
    let Value::Array(frames) = frames else {
        return PoseLogError::Schema {
            file: file.to_string(),
            line: 0,
            message: "frames must be an array of frame objects".to_string(),
        };
    };
    for (i, f) in frames.into_iter().enumerate() {
        if let Err(e) = serde_json::from_value::<FrameV1>(f) {
            let mut err = PoseLogError::from_json(file, &e);
            if let PoseLogError::MissingField { field, .. } = &mut err {
                *field = format!("frames[{i}].{field}");
            } else if let PoseLogError::Schema { message, .. } = &mut err {
                *message = format!("frames[{i}]: {message}");
            }
            return err;
        }
    }
    fallback()
}

fn read_json_lines(file: &str, bytes: &[u8]) -> Result<Read, PoseLogError> {
    let text = decode(file, bytes)?;
    let mut lines = data_lines(text);
    let Some((header_line, header_text)) = lines.next() else {
        return Err(PoseLogError::EmptyFile {
            file: file.to_string(),
        });
    };
    let at_line = |line: usize, e: serde_json::Error| match PoseLogError::from_json(file, &e) {
        PoseLogError::Syntax { message, .. } => PoseLogError::Syntax {
            file: file.to_string(),
            line,
            message,
        },
        PoseLogError::Schema { message, .. } => PoseLogError::Schema {
            file: file.to_string(),
            line,
            message,
        },
        PoseLogError::MissingField { field, .. } => PoseLogError::MissingField {
            file: file.to_string(),
            field,
            expected: format!("required on line {line}"),
        },
        other => other,
    };
    let header: HeaderV1 =
        serde_json::from_str(header_text).map_err(|e| at_line(header_line, e))?;
    if header.frames.is_some() {
        return Err(PoseLogError::Schema {
            file: file.to_string(),
            line: header_line,
            message: "a JSON Lines header has no frames key: frames follow, one per line"
                .to_string(),
        });
    }
    let unknown = unknown_keys(header_text.as_bytes());
    let rows = lines
        .map(|(line, body)| {
            let frame: FrameV1 = serde_json::from_str(body).map_err(|e| at_line(line, e))?;
            raw_pose(file, line, frame)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((header, rows, unknown))
}
