//! Stray Scanner `odometry.csv` in all three published layouts:
//!
//! - 7 columns, no header (the oldest app): `x, y, z, qx, qy, qz, qw`, no
//!   timestamps, so 60 Hz is assumed (with a warning);
//! - 9 columns with the header `timestamp, frame, x, y, z, qx, qy, qz, qw`;
//! - 15 columns (App Store build): the 9 plus `fx, fy, cx, cy,
//!   distortion_center_x, distortion_center_y`, the last two usually empty.
//!
//! `x, y, z` is the raw ARKit camera position; the quaternion is
//! `simd_quatf(transform) * q(180° about x)`, i.e. camera-to-world in **CV**
//! camera axes, converted here to GL by right-multiplying the flip. Per-frame
//! intrinsics are preferred; otherwise `camera_matrix.csv` beside the
//! odometry file (the last frame's K) is attached to every frame.
//!
//! Convention check: one real sample (Husseinhhameed) has its CV image-down
//! axis pointing to world up. The parser keeps the documented CV reading and
//! warns (see [`super::Source::finish`]); `ParseOptions::camera_axes` selects
//! the other reading when the user knows the file holds unflipped GL
//! rotations.

use glam::{DQuat, DVec3};

use super::text::{
    Delimiter, TableShape, data_lines, decode, for_each_row, line_count, numbers, split_fields,
};
use super::{CameraAxes, ParseOptions, ParsedPoseLog, PoseLogError, PoseLogFormat, Source};
use crate::clean::{CleanOptions, RawPose, RawRotation, TimeUnit, clean};
use crate::input::InputFiles;
use crate::track::{Intrinsics, SourceWorld, TrackingState};

/// The rate assumed for the 7-column layout, which has no timestamps.
const ASSUMED_HZ: f64 = 60.0;

/// Column positions of one layout.
struct Columns {
    timestamp: Option<usize>,
    pose: [usize; 7],
    intrinsics: Option<[usize; 4]>,
    /// Field counts a row may have.
    min: usize,
    max: usize,
}

fn from_header(file: &str, line: usize, header: &[&str]) -> Result<Columns, PoseLogError> {
    let names: Vec<String> = header
        .iter()
        .map(|h| h.trim().to_ascii_lowercase())
        .collect();
    let find = |name: &str| names.iter().position(|h| h == name);
    let mut pose = [0; 7];
    for (slot, name) in pose.iter_mut().zip(["x", "y", "z", "qx", "qy", "qz", "qw"]) {
        *slot = find(name).ok_or_else(|| PoseLogError::Syntax {
            file: file.to_string(),
            line,
            message: format!(
                "header has no {name:?} column (expected timestamp, frame, x, y, z, qx, qy, qz, qw)"
            ),
        })?;
    }
    let intrinsics = match (find("fx"), find("fy"), find("cx"), find("cy")) {
        (Some(a), Some(b), Some(c), Some(d)) => Some([a, b, c, d]),
        _ => None,
    };
    let timestamp = find("timestamp");
    let used = pose
        .iter()
        .chain(intrinsics.iter().flatten())
        .chain(timestamp.iter())
        .max()
        .copied()
        .unwrap_or(0);
    Ok(Columns {
        timestamp,
        pose,
        intrinsics,
        min: used + 1,
        max: names.len(),
    })
}

fn from_count(file: &str, line: usize, count: usize) -> Result<Columns, PoseLogError> {
    let with_time = [2, 3, 4, 5, 6, 7, 8];
    match count {
        7 => Ok(Columns {
            timestamp: None,
            pose: [0, 1, 2, 3, 4, 5, 6],
            intrinsics: None,
            min: 7,
            max: 7,
        }),
        9 => Ok(Columns {
            timestamp: Some(0),
            pose: with_time,
            intrinsics: None,
            min: 9,
            max: 9,
        }),
        13..=15 => Ok(Columns {
            timestamp: Some(0),
            pose: with_time,
            intrinsics: Some([9, 10, 11, 12]),
            min: 13,
            max: 15,
        }),
        found => Err(PoseLogError::WrongColumns {
            file: file.to_string(),
            line,
            expected: "7, 9 or 13-15".to_string(),
            found,
        }),
    }
}

const POSE_NAMES: [&str; 7] = ["x", "y", "z", "qx", "qy", "qz", "qw"];

/// Parses a Stray Scanner odometry file.
pub(crate) fn parse(
    input: &InputFiles,
    file: &str,
    options: &ParseOptions,
) -> Result<ParsedPoseLog, PoseLogError> {
    let text = decode(file, super::file(input, file)?)?;
    let Some((first_line, first)) = data_lines(text).next() else {
        return Err(PoseLogError::NoFrames {
            file: file.to_string(),
        });
    };
    let mut fields = Vec::new();
    split_fields(first, Delimiter::Comma, &mut fields);
    let has_header = fields.iter().any(|f| f.parse::<f64>().is_err());
    let columns = if has_header {
        from_header(file, first_line, &fields)?
    } else {
        from_count(file, first_line, fields.len())?
    };
    let expected = if columns.min == columns.max {
        columns.min.to_string()
    } else {
        format!("{}-{}", columns.min, columns.max)
    };
    let mut warnings = Vec::new();
    let mut rows = Vec::with_capacity(line_count(text));
    let mut per_frame_intrinsics = false;
    let shape = TableShape {
        delimiter: Delimiter::Comma,
        skip_header: has_header,
        accept: &|n| (columns.min..=columns.max).contains(&n),
        expected: &expected,
    };
    for_each_row(file, text, &shape, &mut warnings, |row| {
        let mut pose_fields = [""; 7];
        for (slot, &col) in pose_fields.iter_mut().zip(&columns.pose) {
            *slot = row.fields[col];
        }
        let p = numbers(file, row.line, &pose_fields, 0, &POSE_NAMES)?;
        let time = match columns.timestamp {
            Some(col) => numbers(file, row.line, row.fields, col, &["timestamp"])?[0],
            None => rows.len() as f64 / ASSUMED_HZ,
        };
        let intrinsics = match columns.intrinsics {
            Some(cols) => {
                let k = [
                    row.fields[cols[0]],
                    row.fields[cols[1]],
                    row.fields[cols[2]],
                    row.fields[cols[3]],
                ];
                let [fx, fy, cx, cy] = numbers(file, row.line, &k, 0, &["fx", "fy", "cx", "cy"])?;
                per_frame_intrinsics = true;
                Some(Intrinsics {
                    fx,
                    fy,
                    cx,
                    cy,
                    size: None,
                })
            }
            None => None,
        };
        rows.push(RawPose {
            time,
            rotation: RawRotation::Quat(DQuat::from_xyzw(p[3], p[4], p[5], p[6])),
            translation: DVec3::new(p[0], p[1], p[2]),
            intrinsics,
            tracking: TrackingState::Unknown,
            row: row.line,
        });
        Ok(())
    })?;
    if columns.timestamp.is_none() {
        warnings.push(format!(
            "no timestamp column (the oldest Stray layout): assumed {ASSUMED_HZ} Hz"
        ));
    }
    if !per_frame_intrinsics && let Some((path, k)) = camera_matrix(input, file, &mut warnings) {
        for row in &mut rows {
            row.intrinsics = Some(k);
        }
        warnings.push(format!(
            "intrinsics from {path} (the last frame's K) used for every frame"
        ));
    }
    let cv = super::axes_are_cv(options, CameraAxes::Cv);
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
    let axes = if cv {
        "quaternion qx,qy,qz,qw in CV camera axes converted to GL"
    } else {
        "quaternion qx,qy,qz,qw taken as GL camera axes (caller override)"
    };
    let conventions = format!(
        "camera-to-world, position x,y,z raw ARKit, {axes}, ARKit gravity world (+y up), \
         seconds since boot"
    );
    let mut source = Source::camera(PoseLogFormat::StrayScanner, file, conventions);
    source.warnings = warnings;
    Ok(source.finish(cleaned))
}

/// `camera_matrix.csv` beside the odometry file: the exact name, or a
/// `camera_matrix_<tag>.csv` whose tag appears in the odometry file's name.
fn camera_matrix(
    input: &InputFiles,
    odometry: &str,
    warnings: &mut Vec<String>,
) -> Option<(String, Intrinsics)> {
    let (dir, name) = odometry.rsplit_once('/').unwrap_or(("", odometry));
    let odometry_name = name.to_ascii_lowercase();
    let found = input.files.iter().find(|f| {
        let file_name = f.file_name().to_ascii_lowercase();
        f.dir() == dir
            && (file_name == "camera_matrix.csv"
                || file_name
                    .strip_prefix("camera_matrix_")
                    .and_then(|rest| rest.strip_suffix(".csv"))
                    .is_some_and(|tag| !tag.is_empty() && odometry_name.contains(tag)))
    })?;
    match read_camera_matrix(&found.path, &found.bytes) {
        Ok(k) => Some((found.path.clone(), k)),
        Err(e) => {
            warnings.push(format!("ignored {}: {e}", found.path));
            None
        }
    }
}

fn read_camera_matrix(path: &str, bytes: &[u8]) -> Result<Intrinsics, PoseLogError> {
    let text = decode(path, bytes)?;
    let mut k = Vec::with_capacity(9);
    let mut fields = Vec::new();
    for (line, body) in data_lines(text) {
        split_fields(body, Delimiter::Comma, &mut fields);
        if fields.len() != 3 {
            return Err(PoseLogError::WrongColumns {
                file: path.to_string(),
                line,
                expected: "3".to_string(),
                found: fields.len(),
            });
        }
        k.extend(numbers(path, line, &fields, 0, &["k0", "k1", "k2"])?);
    }
    if k.len() != 9 {
        return Err(PoseLogError::Syntax {
            file: path.to_string(),
            line: 1,
            message: format!("expected a 3×3 matrix, found {} numbers", k.len()),
        });
    }
    Ok(Intrinsics {
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        size: None,
    })
}
