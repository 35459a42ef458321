//! [`CaptureUpload`]: the multipart body of `POST /v1/captures`, read as a
//! stream with every cap enforced while reading.

use axum::extract::{FromRequest, Multipart, Request};
use axum::http::header::{CONTENT_LENGTH, CONTENT_TYPE};
use bytes::{Bytes, BytesMut};

use crate::AppState;
use crate::error::AppError;

/// Longest file name kept from a part, characters.
const MAX_FILE_NAME: usize = 255;

/// Largest `options` part, bytes.
const MAX_OPTIONS_BYTES: usize = 64 << 10;

/// One uploaded file.
#[derive(Debug, Clone, PartialEq)]
pub struct UploadPart {
    /// The client's file name (its extension selects the parser).
    pub file_name: String,
    /// Content.
    pub bytes: Bytes,
}

/// The parts of a capture upload.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureUpload {
    /// `pose_log`.
    pub pose_log: UploadPart,
    /// `mesh`.
    pub mesh: UploadPart,
    /// `offset`, optional.
    pub offset: Option<UploadPart>,
    /// `options`, optional, a JSON object.
    pub options: serde_json::Value,
}

impl FromRequest<AppState> for CaptureUpload {
    type Rejection = AppError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, AppError> {
        let limits = &state.config.limits;
        let content_type = req
            .headers()
            .get(CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("");
        if !content_type.starts_with("multipart/form-data") {
            return Err(AppError::UnsupportedMediaType {
                detail: format!(
                    "expected multipart/form-data with parts pose_log, mesh, offset, options; got {:?}",
                    content_type
                ),
            });
        }
        let declared = req
            .headers()
            .get(CONTENT_LENGTH)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse::<u64>().ok());
        if declared.is_some_and(|n| n > limits.max_upload_bytes) {
            return Err(too_large(limits.max_upload_bytes));
        }
        let mut multipart = Multipart::from_request(req, state)
            .await
            .map_err(|e| AppError::bad_request("malformed_multipart", e.body_text()))?;
        let (mut pose_log, mut mesh, mut offset, mut options) = (None, None, None, None);
        while let Some(mut field) = multipart
            .next_field()
            .await
            .map_err(|e| multipart_error(e, limits.max_upload_bytes))?
        {
            let name = field.name().unwrap_or("").to_owned();
            let cap = match name.as_str() {
                "pose_log" => limits.max_upload_bytes,
                "mesh" => limits.max_mesh_bytes,
                "offset" | "options" => MAX_OPTIONS_BYTES as u64,
                other => {
                    return Err(AppError::bad_request(
                        "unknown_part",
                        format!("unknown part {other:?}; send pose_log, mesh, offset, options"),
                    ));
                }
            };
            let file_name: String = field
                .file_name()
                .unwrap_or(&name)
                .chars()
                .take(MAX_FILE_NAME)
                .collect();
            let mut buf = BytesMut::new();
            while let Some(chunk) = field
                .chunk()
                .await
                .map_err(|e| multipart_error(e, limits.max_upload_bytes))?
            {
                if (buf.len() + chunk.len()) as u64 > cap {
                    return Err(part_too_large(&name, cap));
                }
                buf.extend_from_slice(&chunk);
            }
            let part = UploadPart {
                file_name,
                bytes: buf.freeze(),
            };
            let slot = match name.as_str() {
                "pose_log" => &mut pose_log,
                "mesh" => &mut mesh,
                "offset" => &mut offset,
                _ => &mut options,
            };
            if slot.replace(part).is_some() {
                return Err(AppError::bad_request(
                    "duplicate_part",
                    format!("part {name:?} was sent twice"),
                ));
            }
        }
        let missing =
            |n: &str| AppError::bad_request("missing_part", format!("the {n:?} part is required"));
        let options = match options {
            None => serde_json::Value::Object(Default::default()),
            Some(part) => {
                let value: serde_json::Value =
                    serde_json::from_slice(&part.bytes).map_err(|e| {
                        AppError::bad_request("malformed_json", format!("part \"options\": {e}"))
                    })?;
                if !value.is_object() {
                    return Err(AppError::bad_request(
                        "malformed_json",
                        "part \"options\" must be a JSON object",
                    ));
                }
                value
            }
        };
        Ok(Self {
            pose_log: pose_log.ok_or_else(|| missing("pose_log"))?,
            mesh: mesh.ok_or_else(|| missing("mesh"))?,
            offset,
            options,
        })
    }
}

fn too_large(limit: u64) -> AppError {
    AppError::PayloadTooLarge {
        code: "upload_too_large",
        detail: format!("the upload is larger than {limit} bytes"),
    }
}

fn part_too_large(name: &str, limit: u64) -> AppError {
    let code = match name {
        "mesh" => "mesh_too_large",
        "pose_log" => "upload_too_large",
        _ => "part_too_large",
    };
    AppError::PayloadTooLarge {
        code,
        detail: format!("part {name:?} is larger than {limit} bytes"),
    }
}

fn multipart_error(err: axum::extract::multipart::MultipartError, limit: u64) -> AppError {
    if err.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
        too_large(limit)
    } else {
        AppError::bad_request("malformed_multipart", err.body_text())
    }
}
