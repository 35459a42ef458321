//! The server's one call into `capture-format`: uploaded bytes and options
//! in, an object track, a mesh and the ingestion report out, with the
//! server's caps applied. Used at upload time (to validate and report) and
//! again by a job run (captures are stored as uploaded and re-ingested, so
//! no second capture schema is needed).

use bytes::Bytes;
use capture_format::poselog::CameraAxes;
use capture_format::{
    CaptureOptions, InputFiles, MeshOptions, MeshUnit, ObjectMesh, ObjectTrack, PoseLogFormat,
    UpAxis, ZipLimits, load_capture,
};
use glam::DVec3;

use crate::api::{CameraAxesName, CaptureOptionsBody, MeshUnitName, MeshUpAxis};
use crate::config::LimitsConfig;
use crate::error::AppError;

/// A capture's files as uploaded.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureFiles {
    /// Pose log file name (selects the parser).
    pub pose_log_name: String,
    /// Pose log bytes (a file or a zip).
    pub pose_log: Bytes,
    /// Mesh file name (selects the reader).
    pub mesh_name: String,
    /// Mesh bytes.
    pub mesh: Bytes,
    /// Rig offset JSON.
    pub offset: Option<Bytes>,
    /// The `options` part, a JSON object.
    pub options: serde_json::Value,
}

/// What ingestion made of a capture.
#[derive(Debug, Clone)]
pub struct Ingested {
    /// Object motion, internal frame, 30 fps.
    pub track: ObjectTrack,
    /// Object mesh.
    pub mesh: ObjectMesh,
    /// `CaptureReport::to_json()`.
    pub report: serde_json::Value,
    /// Frames over all segments.
    pub frames: u64,
    /// Seconds of motion over all segments.
    pub duration_s: f64,
}

/// Ingests `files` under `limits`. Blocking (parsing, zip inflation): call
/// it from a blocking thread.
pub fn ingest(files: &CaptureFiles, limits: &LimitsConfig) -> Result<Ingested, AppError> {
    if files.mesh.len() as u64 > limits.max_mesh_bytes {
        return Err(AppError::PayloadTooLarge {
            code: "mesh_too_large",
            detail: format!(
                "the mesh is {} bytes, more than the limit of {}",
                files.mesh.len(),
                limits.max_mesh_bytes
            ),
        });
    }
    let body: CaptureOptionsBody = serde_json::from_value(files.options.clone()).map_err(|e| {
        AppError::unprocessable("invalid_options", format!("part \"options\": {e}"))
    })?;
    let options = capture_options(&body, limits)?;
    let zip_limits = ZipLimits {
        max_entries: limits.zip_max_entries,
        max_entry_bytes: limits.zip_max_entry_bytes,
        max_total_bytes: limits.zip_max_total_bytes,
        max_ratio: limits.zip_max_ratio,
    };
    let input = InputFiles::from_bytes(&files.pose_log_name, files.pose_log.to_vec(), &zip_limits)?;
    let capture = load_capture(
        &input,
        &files.mesh_name,
        &files.mesh,
        files.offset.as_deref(),
        &options,
    )?;
    let frames = capture.track.frame_count() as u64;
    let duration_s = frames as f64 / capture.track.fps;
    Ok(Ingested {
        report: capture.report.to_json(),
        track: capture.track,
        mesh: capture.mesh,
        frames,
        duration_s,
    })
}

fn capture_options(
    body: &CaptureOptionsBody,
    limits: &LimitsConfig,
) -> Result<CaptureOptions, AppError> {
    let format = match &body.format {
        None => None,
        Some(name) => Some(PoseLogFormat::from_name(name).ok_or_else(|| {
            let known: Vec<&str> = PoseLogFormat::ALL.iter().map(|f| f.name()).collect();
            AppError::unprocessable(
                "invalid_options",
                format!(
                    "unknown pose-log format {name:?}; known: {}",
                    known.join(", ")
                ),
            )
        })?),
    };
    let up = body.up.map(|[x, y, z]| DVec3::new(x, y, z));
    if up.is_some_and(|u| !u.is_finite() || u.length() < 1e-9) {
        return Err(AppError::unprocessable(
            "invalid_options",
            "up must be a finite, non-zero vector",
        ));
    }
    Ok(CaptureOptions {
        format,
        camera_axes: body.camera_axes.map(|axes| match axes {
            CameraAxesName::Gl => CameraAxes::Gl,
            CameraAxesName::Cv => CameraAxes::Cv,
        }),
        up,
        floor_height: body.floor_height,
        max_duration_s: limits.max_capture_duration_s,
        mesh: MeshOptions {
            up_axis: match body.mesh_up_axis {
                None | Some(MeshUpAxis::Auto) => None,
                Some(MeshUpAxis::Y) => Some(UpAxis::Y),
                Some(MeshUpAxis::Z) => Some(UpAxis::Z),
            },
            unit: body.mesh_unit.map(|u| match u {
                MeshUnitName::Metre => MeshUnit::Metre,
                MeshUnitName::Centimetre => MeshUnit::Centimetre,
                MeshUnitName::Millimetre => MeshUnit::Millimetre,
            }),
            max_vertices: limits.max_mesh_vertices,
        },
        ..CaptureOptions::default()
    })
}
