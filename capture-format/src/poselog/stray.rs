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
//! axis pointing to world up. For the 9- and 15-column layouts the parser
//! keeps the documented CV reading and warns (see [`super::Source::finish`]);
//! `ParseOptions::camera_axes` selects the other reading when the user knows
//! the file holds unflipped GL rotations.
//!
//! The 7-column layout comes from the oldest app releases, some of which
//! wrote the raw ARKit (GL) quaternion, so there the convention is decided
//! from the data (see [`vote_axes`]): ARKit's world is gravity-aligned, and a
//! handheld phone's image-down axis, or in portrait its view direction,
//! points toward the floor. Ambiguous data keep the documented CV reading
//! with a warning; `ParseOptions::camera_axes` still overrides.

use glam::{DQuat, DVec3};

use super::text::{
    Delimiter, TableShape, data_lines, decode, for_each_row, line_count, numbers, split_fields,
};
use super::{CameraAxes, ParseOptions, ParsedPoseLog, PoseLogError, PoseLogFormat, Source};
use crate::clean::{CleanOptions, RawPose, RawRotation, TimeUnit, clean};
use crate::input::InputFiles;
use crate::track::{CameraFrame, Intrinsics, SourceWorld, TrackingState};

/// The rate assumed for the 7-column layout, which has no timestamps.
const ASSUMED_HZ: f64 = 60.0;

/// A camera axis closer to horizontal than this (|sin elevation|, about 6°)
/// says nothing about which way is down.
const MIN_VERTICAL: f64 = 0.1;

/// Share of frames that must agree before the 7-column convention is taken
/// from the data rather than the documentation.
const MIN_AGREEMENT: f64 = 0.75;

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
    let seven_columns = columns.timestamp.is_none();
    if seven_columns {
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
    let clean_options = |cv: bool| CleanOptions {
        file: file.to_string(),
        time_unit: Some(TimeUnit::Seconds),
        camera_axes_cv: cv,
        file_order_is_time_order: true,
        first_identity_is_valid: false,
    };
    let (cleaned, axes) = match options.camera_axes {
        Some(forced) => {
            let cv = forced == CameraAxes::Cv;
            let cleaned = clean(rows, SourceWorld::ArkitGravity, &clean_options(cv))?;
            let axes = if cv && !seven_columns {
                // The documented reading: the wording 9/15-column reports always had.
                "quaternion qx,qy,qz,qw in CV camera axes converted to GL".to_string()
            } else if cv {
                "quaternion qx,qy,qz,qw in CV camera axes converted to GL (caller override)"
                    .to_string()
            } else {
                "quaternion qx,qy,qz,qw taken as GL camera axes (caller override)".to_string()
            };
            (cleaned, axes)
        }
        None if seven_columns => {
            // Clean in the documented reading, then let the frames vote; the
            // GL reading is cleaned again from the same rows so it is exactly
            // what the override would give.
            let as_cv = clean(
                rows.clone(),
                SourceWorld::ArkitGravity,
                &clean_options(true),
            )?;
            let vote = vote_axes(&as_cv.track.frames);
            match vote.decision() {
                Some(CameraAxes::Gl) => {
                    let evidence = vote.evidence(CameraAxes::Gl);
                    warnings.push(format!(
                        "stray 7-column: quaternions read as GL (ARKit) camera axes, not the \
                         documented CV: {evidence} (set camera_axes to override)"
                    ));
                    let cleaned = clean(rows, SourceWorld::ArkitGravity, &clean_options(false))?;
                    let axes = format!(
                        "quaternion qx,qy,qz,qw read as GL (ARKit) camera axes (stray 7-column, \
                         detected: {evidence})"
                    );
                    (cleaned, axes)
                }
                Some(CameraAxes::Cv) => {
                    let axes = format!(
                        "quaternion qx,qy,qz,qw in CV camera axes converted to GL (stray \
                         7-column, detected: {})",
                        vote.evidence(CameraAxes::Cv)
                    );
                    (as_cv, axes)
                }
                None => {
                    warnings.push(format!(
                        "stray 7-column: the data do not tell GL from CV camera axes ({}); kept \
                         the documented CV reading (set camera_axes to override)",
                        vote.summary()
                    ));
                    let axes = "quaternion qx,qy,qz,qw in CV camera axes converted to GL \
                                (stray 7-column, documented reading: the data did not decide)"
                        .to_string();
                    (as_cv, axes)
                }
            }
        }
        None => {
            let cleaned = clean(rows, SourceWorld::ArkitGravity, &clean_options(true))?;
            let axes = "quaternion qx,qy,qz,qw in CV camera axes converted to GL".to_string();
            (cleaned, axes)
        }
    };
    let time = if seven_columns {
        format!("no timestamps (frame index at {ASSUMED_HZ} Hz)")
    } else {
        "seconds since boot".to_string()
    };
    let conventions = format!(
        "camera-to-world, position x,y,z raw ARKit, {axes}, ARKit gravity world (+y up), {time}"
    );
    let mut source = Source::camera(PoseLogFormat::StrayScanner, file, conventions);
    source.warnings = warnings;
    Ok(source.finish(cleaned))
}

/// How the frames of a track, read in the CV convention, vote on which
/// camera-axis convention the file used.
///
/// The two readings differ by 180° about camera x (`R_gl = R_cv · F`), so
/// world-down in camera axes is `(x, y, z)` in one and `(x, −y, −z)` in the
/// other: camera x (vertical in portrait) cannot tell them apart, camera y
/// (image-down is −y in GL) and z (the view is −z) can. Each frame votes with
/// whichever of y and z is more vertical in it: in landscape the image-down
/// axis should point to the floor; in portrait (y near horizontal) the camera
/// should look toward the floor, as it does when filming a person or an
/// object. Frames with both axes within [`MIN_VERTICAL`] of horizontal abstain.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct AxesVote {
    frames: usize,
    /// Image-down toward the floor in the CV reading (votes CV).
    down_cv: usize,
    /// Image-down toward the sky in the CV reading (votes GL).
    down_gl: usize,
    /// Looking toward the floor in the CV reading, y horizontal (votes CV).
    view_cv: usize,
    /// Looking toward the sky in the CV reading, y horizontal (votes GL).
    view_gl: usize,
}

fn vote_axes(frames: &[CameraFrame]) -> AxesVote {
    let mut vote = AxesVote {
        frames: frames.len(),
        ..AxesVote::default()
    };
    for frame in frames {
        // World-down in the GL camera axes of the CV reading.
        let down = frame.pose.rotation.conjugate() * DVec3::NEG_Y;
        let (component, cv, gl) = if down.y.abs() >= down.z.abs() {
            (down.y, &mut vote.down_cv, &mut vote.down_gl)
        } else {
            (down.z, &mut vote.view_cv, &mut vote.view_gl)
        };
        // Negative y: world-down is along GL image-down (−y); negative z:
        // along the view (−z).
        if component <= -MIN_VERTICAL {
            *cv += 1;
        } else if component >= MIN_VERTICAL {
            *gl += 1;
        }
    }
    vote
}

impl AxesVote {
    /// The convention most frames agree on, if at least [`MIN_AGREEMENT`]
    /// of them do.
    fn decision(&self) -> Option<CameraAxes> {
        let need = MIN_AGREEMENT * self.frames as f64;
        if self.frames == 0 {
            None
        } else if (self.down_gl + self.view_gl) as f64 >= need {
            Some(CameraAxes::Gl)
        } else if (self.down_cv + self.view_cv) as f64 >= need {
            Some(CameraAxes::Cv)
        } else {
            None
        }
    }

    fn percent(&self, count: usize) -> String {
        format!("{:.0}%", 100.0 * count as f64 / self.frames.max(1) as f64)
    }

    /// Why `axes` won, in words.
    fn evidence(&self, axes: CameraAxes) -> String {
        let (down, view, direction) = match axes {
            CameraAxes::Gl => (self.down_gl, self.view_gl, "up"),
            CameraAxes::Cv => (self.down_cv, self.view_cv, "down"),
        };
        let mut parts = Vec::new();
        if down > 0 {
            parts.push(format!(
                "image-down points to world {direction} in the CV reading on {} of frames",
                self.percent(down)
            ));
        }
        if view > 0 {
            parts.push(format!(
                "the camera looks {direction} in the CV reading on {} of frames held with \
                 image-down near horizontal (portrait)",
                self.percent(view)
            ));
        }
        parts.join(" and ")
    }

    /// Every count, for the ambiguous case.
    fn summary(&self) -> String {
        let abstained = self.frames - self.down_cv - self.down_gl - self.view_cv - self.view_gl;
        format!(
            "in the CV reading image-down points to world down on {} and up on {} of frames, \
             the camera looks down on {} and up on {} (image-down near horizontal), {} too \
             close to level to tell",
            self.percent(self.down_cv),
            self.percent(self.down_gl),
            self.percent(self.view_cv),
            self.percent(self.view_gl),
            self.percent(abstained)
        )
    }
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
