//! 3D Scanner App (Laan Labs) "All Data" export: one `frame_NNNNN.json` per
//! frame with `cameraPoseARFrame` (16 numbers, row-major camera-to-world, GL
//! camera axes, ARKit world), `intrinsics` (9 numbers, row-major:
//! fx = [0], cx = [2], fy = [4], cy = [5]) and `time` (uptime seconds).
//! Some frame files may be missing; frames are ordered by `time`.

use serde::Deserialize;

use super::detect::{ROOT_DIR, files_in};
use super::layout::row_major_4x4;
use super::{CameraAxes, ParseOptions, ParsedPoseLog, PoseLogError, PoseLogFormat, Source};
use crate::clean::{CleanOptions, RawPose, RawRotation, TimeUnit, clean};
use crate::input::InputFiles;
use crate::track::{Intrinsics, SourceWorld, TrackingState};

/// The keys of one frame file this reader uses (file schema).
#[derive(Debug, Deserialize)]
struct FrameFile {
    #[serde(rename = "cameraPoseARFrame")]
    pose: Vec<f64>,
    intrinsics: Option<Vec<f64>>,
    time: f64,
}

fn is_frame_file(name: &str) -> bool {
    name.starts_with("frame_") && name.ends_with(".json")
}

/// Parses the frame JSONs of one 3D Scanner App folder.
pub(crate) fn parse(
    input: &InputFiles,
    dir: &str,
    options: &ParseOptions,
) -> Result<ParsedPoseLog, PoseLogError> {
    let mut rows = Vec::new();
    for (i, f) in files_in(input, dir)
        .filter(|f| is_frame_file(f.file_name()))
        .enumerate()
    {
        let frame: FrameFile =
            serde_json::from_slice(&f.bytes).map_err(|e| PoseLogError::from_json(&f.path, &e))?;
        let (rotation, translation) = row_major_4x4(&f.path, i, &frame.pose)?;
        let intrinsics = frame.intrinsics.as_deref().and_then(|k| {
            (k.len() == 9).then(|| Intrinsics {
                fx: k[0],
                fy: k[4],
                cx: k[2],
                cy: k[5],
                size: None,
            })
        });
        rows.push(RawPose {
            time: frame.time,
            rotation: RawRotation::Matrix(rotation),
            translation,
            intrinsics,
            tracking: TrackingState::Unknown,
            row: i,
        });
    }
    let label = if dir == ROOT_DIR { "." } else { dir };
    let cv = super::axes_are_cv(options, CameraAxes::Gl);
    let cleaned = clean(
        rows,
        SourceWorld::ArkitGravity,
        &CleanOptions {
            file: label.to_string(),
            time_unit: Some(TimeUnit::Seconds),
            camera_axes_cv: cv,
            file_order_is_time_order: false,
            first_identity_is_valid: false,
        },
    )?;
    let conventions = format!(
        "camera-to-world, cameraPoseARFrame 4×4 row-major, {} camera axes, ARKit world (+y up; \
         may be gravity and heading), seconds since boot",
        if cv { "CV (caller override)" } else { "GL" }
    );
    Ok(Source::camera(PoseLogFormat::ThreeDScannerApp, label, conventions).finish(cleaned))
}
