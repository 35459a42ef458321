//! Record3D: the `metadata` JSON inside a `.r3d` zip, or `metadata.json` of
//! the "EXR + JPG" export.
//!
//! `poses[i] = [qx, qy, qz, qw, px, py, pz]`, camera-to-world in GL camera
//! axes, in the **first camera's** frame (pose 0 is identity; the world is
//! neither gravity-aligned nor y-up, so up has to be estimated later). Time
//! is `frameTimestamps` (s, relative, newer exports) or `index / fps`.
//! Intrinsics: `perFrameIntrinsicCoeffs` (`[fx, fy, cx, cy]` per frame) when
//! present, else `K` (9 numbers, column-major, first frame only) for every
//! frame, for the `w` × `h` RGB image. A FaceID (selfie) recording has only
//! identity poses and no world tracking: it is rejected.

use glam::{DQuat, DVec3};
use serde::Deserialize;

use super::{CameraAxes, ParseOptions, ParsedPoseLog, PoseLogError, PoseLogFormat, Source};
use crate::clean::{CleanOptions, RawPose, RawRotation, TimeUnit, clean, is_identity};
use crate::input::InputFiles;
use crate::track::{Intrinsics, SourceWorld, TrackingState};

/// The rate assumed when `fps` is missing.
const ASSUMED_FPS: f64 = 60.0;

/// The metadata keys this reader uses (file schema; unknown keys ignored).
#[derive(Debug, Deserialize)]
struct MetadataFile {
    w: Option<u32>,
    h: Option<u32>,
    fps: Option<f64>,
    #[serde(rename = "K")]
    k: Option<Vec<f64>>,
    poses: Vec<Vec<f64>>,
    #[serde(rename = "frameTimestamps")]
    frame_timestamps: Option<Vec<f64>>,
    #[serde(rename = "perFrameIntrinsicCoeffs")]
    per_frame_intrinsics: Option<Vec<Vec<f64>>>,
}

/// Parses Record3D metadata.
pub(crate) fn parse(
    input: &InputFiles,
    file: &str,
    options: &ParseOptions,
) -> Result<ParsedPoseLog, PoseLogError> {
    let bytes = super::file(input, file)?;
    let meta: MetadataFile =
        serde_json::from_slice(bytes).map_err(|e| PoseLogError::from_json(file, &e))?;
    let mut warnings = Vec::new();
    if let Some(i) = meta.poses.iter().position(|p| p.len() != 7) {
        return Err(PoseLogError::Schema {
            file: file.to_string(),
            line: 0,
            message: format!(
                "poses[{i}] has {} numbers, expected 7 (qx, qy, qz, qw, px, py, pz)",
                meta.poses[i].len()
            ),
        });
    }
    // The cleaning step refuses such logs too; here the message can say why
    // a Record3D file has them (pose 0 alone is identity by definition).
    let identity = |p: &[f64]| {
        is_identity(
            DQuat::from_xyzw(p[0], p[1], p[2], p[3]),
            DVec3::new(p[4], p[5], p[6]),
        )
    };
    if meta.poses.len() > 1 && meta.poses.iter().all(|p| identity(p)) {
        return Err(PoseLogError::AllFramesInvalid {
            file: file.to_string(),
            reason: format!(
                "all {} poses are identity: a FaceID (selfie) recording, which has no world \
                 tracking",
                meta.poses.len()
            ),
        });
    }
    let fps = match meta.fps {
        Some(fps) if fps.is_finite() && fps > 0.0 => fps,
        _ => {
            warnings.push(format!("no usable fps key: assumed {ASSUMED_FPS} Hz"));
            ASSUMED_FPS
        }
    };
    let timestamps = match meta.frame_timestamps {
        Some(ts) if ts.len() == meta.poses.len() => Some(ts),
        Some(ts) => {
            warnings.push(format!(
                "frameTimestamps has {} entries for {} poses: ignored, times from fps",
                ts.len(),
                meta.poses.len()
            ));
            None
        }
        None => None,
    };
    let size = meta.w.zip(meta.h);
    let first_k = meta.k.as_deref().and_then(|k| {
        (k.len() == 9).then(|| Intrinsics {
            fx: k[0],
            fy: k[4],
            cx: k[6],
            cy: k[7],
            size,
        })
    });
    let per_frame = meta
        .per_frame_intrinsics
        .filter(|v| v.len() == meta.poses.len() && v.iter().all(|c| c.len() == 4));
    let rows: Vec<RawPose> = meta
        .poses
        .iter()
        .enumerate()
        .map(|(i, p)| RawPose {
            time: timestamps.as_ref().map_or(i as f64 / fps, |ts| ts[i]),
            rotation: RawRotation::Quat(DQuat::from_xyzw(p[0], p[1], p[2], p[3])),
            translation: DVec3::new(p[4], p[5], p[6]),
            intrinsics: match &per_frame {
                Some(coeffs) => Some(Intrinsics {
                    fx: coeffs[i][0],
                    fy: coeffs[i][1],
                    cx: coeffs[i][2],
                    cy: coeffs[i][3],
                    size,
                }),
                None => first_k,
            },
            tracking: TrackingState::Unknown,
            row: i,
        })
        .collect();
    let cv = super::axes_are_cv(options, CameraAxes::Gl);
    let cleaned = clean(
        rows,
        SourceWorld::FirstCamera,
        &CleanOptions {
            file: file.to_string(),
            time_unit: Some(TimeUnit::Seconds),
            camera_axes_cv: cv,
            file_order_is_time_order: true,
            first_identity_is_valid: true,
        },
    )?;
    let conventions = format!(
        "camera-to-world, [qx,qy,qz,qw,px,py,pz], {} camera axes, first-camera world (not \
         gravity aligned), {}",
        if cv { "CV (caller override)" } else { "GL" },
        if timestamps.is_some() {
            "frameTimestamps in seconds".to_string()
        } else {
            format!("time = frame index / {fps} fps")
        }
    );
    let mut source = Source::camera(PoseLogFormat::Record3d, file, conventions);
    source.warnings = warnings;
    Ok(source.finish(cleaned))
}
