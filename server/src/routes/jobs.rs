//! Handlers of `/v1/jobs`.

use std::convert::Infallible;

use axum::Json;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderName, HeaderValue, StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use futures::Stream;

use crate::AppState;
use crate::api::{CreateJobRequest, JobList, JobListQuery, JobResponse, OutputQuery, Problem};
use crate::auth::Tenant;
use crate::downloads;
use crate::error::AppError;
use crate::jobs::events;
use crate::routes::extract::{AppJson, AppPath, AppQuery};

/// Header naming a replayed idempotent request.
const REPLAYED: HeaderName = HeaderName::from_static("idempotent-replayed");

/// Queue a synthesis job for a capture. With an `Idempotency-Key` header, a
/// retried request returns the job the first one made.
#[utoipa::path(
    post,
    path = "/v1/jobs",
    tag = "jobs",
    request_body = CreateJobRequest,
    params(("Idempotency-Key" = Option<String>, Header, description = "Makes retries safe: the same key and body return the same job")),
    responses(
        (status = 202, description = "Queued (or replayed)", body = JobResponse,
            headers(("Location" = String, description = "The job's URL"),
                    ("Idempotent-Replayed" = Option<String>, description = "`true` when an earlier request made this job"))),
        (status = 400, description = "Malformed JSON or key", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No valid token", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such capture for this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not application/json", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid parameters, or a reused idempotency key", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "Too many queued jobs for this tenant", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u64, description = "Seconds to wait"))),
    ),
    security(("bearer" = []))
)]
pub async fn create_job(
    State(state): State<AppState>,
    tenant: Tenant,
    headers: HeaderMap,
    AppJson(req): AppJson<CreateJobRequest>,
) -> Result<Response, AppError> {
    let key = match headers.get("idempotency-key") {
        None => None,
        Some(v) => Some(v.to_str().map_err(|_| {
            AppError::bad_request("invalid_idempotency_key", "Idempotency-Key must be ASCII")
        })?),
    };
    let submitted = state.jobs.submit(&tenant, req, key).await?;
    let location = format!("/v1/jobs/{}", submitted.job.id);
    let mut response = (
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        Json(submitted.job),
    )
        .into_response();
    if !submitted.created {
        response
            .headers_mut()
            .insert(REPLAYED, HeaderValue::from_static("true"));
    }
    Ok(response)
}

/// The tenant's jobs, newest first, with cursor pagination.
#[utoipa::path(
    get,
    path = "/v1/jobs",
    tag = "jobs",
    params(JobListQuery),
    responses(
        (status = 200, description = "A page of jobs", body = JobList),
        (status = 400, description = "Bad query", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No valid token", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []))
)]
pub async fn list_jobs(
    State(state): State<AppState>,
    tenant: Tenant,
    AppQuery(query): AppQuery<JobListQuery>,
) -> Result<Json<JobList>, AppError> {
    Ok(Json(state.jobs.list(&tenant, query).await?))
}

/// A job: state, progress, timestamps, error, outputs.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The job", body = JobResponse),
        (status = 401, description = "No valid token", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job for this tenant", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []))
)]
pub async fn get_job(
    State(state): State<AppState>,
    tenant: Tenant,
    AppPath(id): AppPath<String>,
) -> Result<Json<JobResponse>, AppError> {
    Ok(Json(state.jobs.get(&tenant, &id).await?))
}

/// Cancel a job. A queued job is canceled at once (200); a running one is
/// stopped within one denoising step (202, then state `canceled`).
#[utoipa::path(
    post,
    path = "/v1/jobs/{id}/cancel",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "Canceled", body = JobResponse),
        (status = 202, description = "Stop requested; the job is still running", body = JobResponse),
        (status = 401, description = "No valid token", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job for this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The job already finished", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []))
)]
pub async fn cancel_job(
    State(state): State<AppState>,
    tenant: Tenant,
    AppPath(id): AppPath<String>,
) -> Result<(StatusCode, Json<JobResponse>), AppError> {
    let outcome = state.jobs.cancel(&tenant, &id).await?;
    let status = if outcome.done {
        StatusCode::OK
    } else {
        StatusCode::ACCEPTED
    };
    Ok((status, Json(outcome.job)))
}

/// Server-sent events: `job` (the whole job, first and on every state
/// change) and `progress` (a `JobProgress`, up to ten a second while
/// running). The stream ends after the job reaches a final state.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}/events",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "An event stream", content_type = "text/event-stream", body = String),
        (status = 401, description = "No valid token", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job for this tenant", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []))
)]
pub async fn job_events(
    State(state): State<AppState>,
    tenant: Tenant,
    AppPath(id): AppPath<String>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, AppError> {
    let stream = events::stream(state.jobs.clone(), tenant, id).await?;
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}

/// Download an output file. Supports `Range` (one range), `If-None-Match`
/// and `If-Range`; the `ETag` is the SHA-256 of the content.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}/outputs/{format}",
    tag = "jobs",
    params(
        ("id" = String, Path, description = "Job id"),
        ("format" = String, Path, description = "`json`, `glb`, `bvh` or `npz`"),
        OutputQuery,
    ),
    responses(
        (status = 200, description = "The file", content_type = "application/octet-stream", body = Vec<u8>),
        (status = 206, description = "Part of the file", content_type = "application/octet-stream", body = Vec<u8>),
        (status = 304, description = "Not modified"),
        (status = 401, description = "No valid token", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job, format or sample", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The job has not succeeded", body = Problem, content_type = "application/problem+json"),
        (status = 416, description = "Range outside the file", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []))
)]
pub async fn get_output(
    State(state): State<AppState>,
    tenant: Tenant,
    AppPath((id, format)): AppPath<(String, String)>,
    AppQuery(query): AppQuery<OutputQuery>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let sample = query.sample.unwrap_or(0);
    let output = state.jobs.output(&tenant, &id, &format, sample).await?;
    downloads::respond(&state.store, &id, &output, &headers).await
}
