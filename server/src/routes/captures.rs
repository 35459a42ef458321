//! Handlers of `/v1/captures`.

use axum::Json;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;

use crate::AppState;
use crate::api::{CaptureResponse, CaptureUploadForm, Problem};
use crate::auth::Tenant;
use crate::captures::upload::CaptureUpload;
use crate::error::AppError;
use crate::routes::extract::AppPath;

/// Upload a capture: a pose log (any supported format, or a zip export), the
/// object's mesh, and optionally the rig offset and ingestion options. The
/// files are ingested at once; the answer carries the full report.
#[utoipa::path(
    post,
    path = "/v1/captures",
    tag = "captures",
    request_body(content = CaptureUploadForm, content_type = "multipart/form-data"),
    responses(
        (status = 201, description = "Stored and ingested", body = CaptureResponse,
            headers(("Location" = String, description = "The capture's URL"))),
        (status = 400, description = "Missing, duplicate or unknown part; malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No valid token", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Upload, mesh or zip content over a limit", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not multipart/form-data", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Unreadable content: unknown format, zip slip, zip bomb, bad mesh, too long", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []))
)]
pub async fn create_capture(
    State(state): State<AppState>,
    tenant: Tenant,
    upload: CaptureUpload,
) -> Result<impl IntoResponse, AppError> {
    let capture = state.captures.create(&tenant, upload).await?;
    let location = format!("/v1/captures/{}", capture.id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(capture),
    ))
}

/// A capture and its ingestion report.
#[utoipa::path(
    get,
    path = "/v1/captures/{id}",
    tag = "captures",
    params(("id" = String, Path, description = "Capture id")),
    responses(
        (status = 200, description = "The capture", body = CaptureResponse),
        (status = 401, description = "No valid token", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such capture for this tenant", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []))
)]
pub async fn get_capture(
    State(state): State<AppState>,
    tenant: Tenant,
    AppPath(id): AppPath<String>,
) -> Result<Json<CaptureResponse>, AppError> {
    Ok(Json(state.captures.get(&tenant, &id).await?))
}

/// Delete a capture and its files (refused while a queued or running job
/// uses it).
#[utoipa::path(
    delete,
    path = "/v1/captures/{id}",
    tag = "captures",
    params(("id" = String, Path, description = "Capture id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 401, description = "No valid token", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such capture for this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "A queued or running job uses it", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []))
)]
pub async fn delete_capture(
    State(state): State<AppState>,
    tenant: Tenant,
    AppPath(id): AppPath<String>,
) -> Result<StatusCode, AppError> {
    state.captures.delete(&tenant, &id).await?;
    Ok(StatusCode::NO_CONTENT)
}
