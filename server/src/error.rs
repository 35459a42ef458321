//! [`AppError`]: the one error type of every handler, and its RFC 7807
//! `application/problem+json` response.
//!
//! Each crate error has one `From` impl here, so handlers and services use
//! `?`. Client errors (4xx) carry a stable machine-readable `code` and a
//! message that is safe to show. Server errors (5xx) answer only that
//! something failed; the cause travels in a response extension
//! ([`InternalCause`]) and is logged by `middleware::observe`, so turning an
//! error into a response has no side effect.

use std::sync::Arc;

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

use crate::api::Problem;

/// Boxed source error of an internal failure.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Everything a request can fail with.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AppError {
    /// The request is malformed: bad JSON, a missing multipart part, a bad
    /// query parameter (400).
    #[error("{detail}")]
    BadRequest {
        /// Stable code, e.g. `malformed_json`, `missing_part`.
        code: &'static str,
        /// What was wrong, for people.
        detail: String,
    },
    /// No valid bearer token (401).
    #[error("{detail}")]
    Unauthorized {
        /// Why the credentials were refused.
        detail: String,
    },
    /// The resource does not exist, or belongs to another tenant (404).
    #[error("{detail}")]
    NotFound {
        /// Stable code, e.g. `capture_not_found`.
        code: &'static str,
        /// What was looked up.
        detail: String,
    },
    /// The request conflicts with the resource's state (409).
    #[error("{detail}")]
    Conflict {
        /// Stable code, e.g. `job_finished`.
        code: &'static str,
        /// What the state is.
        detail: String,
    },
    /// The route exists but not with this method (405).
    #[error("{detail}")]
    MethodNotAllowed {
        /// Which method was refused.
        detail: String,
    },
    /// The body or one of its parts is larger than allowed (413).
    #[error("{detail}")]
    PayloadTooLarge {
        /// Stable code, e.g. `upload_too_large`, `mesh_too_large`.
        code: &'static str,
        /// Which limit, and its value.
        detail: String,
    },
    /// The request's content type is not the one this route takes (415).
    #[error("{detail}")]
    UnsupportedMediaType {
        /// What was expected and what came.
        detail: String,
    },
    /// A `Range` header asks for bytes outside the file (416).
    #[error("range not satisfiable for a file of {size} bytes")]
    RangeNotSatisfiable {
        /// The file's size in bytes.
        size: u64,
    },
    /// The request is well-formed but its content is unusable (422).
    #[error("{detail}")]
    Unprocessable {
        /// Stable code, e.g. `unknown_format`, `zip_bomb`.
        code: &'static str,
        /// What was wrong with the content.
        detail: String,
    },
    /// The tenant has too much work queued (429).
    #[error("{detail}")]
    TooManyRequests {
        /// Stable code, e.g. `queue_full`.
        code: &'static str,
        /// Which limit.
        detail: String,
        /// Suggested wait, seconds (sent as `Retry-After`).
        retry_after_s: u64,
    },
    /// The request took longer than the configured limit (408).
    #[error("the request took longer than {limit_s} s")]
    Timeout {
        /// The limit, seconds.
        limit_s: u64,
    },
    /// A dependency (database, model) is not ready (503).
    #[error("{detail}")]
    Unavailable {
        /// Stable code, e.g. `not_ready`.
        code: &'static str,
        /// What is not ready.
        detail: String,
    },
    /// A bug or an infrastructure failure (500); details go to the log only.
    #[error("internal error: {0}")]
    Internal(#[source] BoxError),
}

/// The cause of a 5xx response, attached to the response for the logging
/// middleware.
#[derive(Debug, Clone)]
pub struct InternalCause(pub Arc<str>);

impl AppError {
    /// A 400 with `code`.
    pub fn bad_request(code: &'static str, detail: impl Into<String>) -> Self {
        Self::BadRequest {
            code,
            detail: detail.into(),
        }
    }

    /// A 404 with `code`.
    pub fn not_found(code: &'static str, detail: impl Into<String>) -> Self {
        Self::NotFound {
            code,
            detail: detail.into(),
        }
    }

    /// A 422 with `code`.
    pub fn unprocessable(code: &'static str, detail: impl Into<String>) -> Self {
        Self::Unprocessable {
            code,
            detail: detail.into(),
        }
    }

    /// A 500 from any error.
    pub fn internal(err: impl Into<BoxError>) -> Self {
        Self::Internal(err.into())
    }

    /// The HTTP status of this error.
    pub fn status(&self) -> StatusCode {
        match self {
            Self::BadRequest { .. } => StatusCode::BAD_REQUEST,
            Self::Unauthorized { .. } => StatusCode::UNAUTHORIZED,
            Self::NotFound { .. } => StatusCode::NOT_FOUND,
            Self::Conflict { .. } => StatusCode::CONFLICT,
            Self::MethodNotAllowed { .. } => StatusCode::METHOD_NOT_ALLOWED,
            Self::PayloadTooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            Self::UnsupportedMediaType { .. } => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Self::RangeNotSatisfiable { .. } => StatusCode::RANGE_NOT_SATISFIABLE,
            Self::Unprocessable { .. } => StatusCode::UNPROCESSABLE_ENTITY,
            Self::TooManyRequests { .. } => StatusCode::TOO_MANY_REQUESTS,
            Self::Timeout { .. } => StatusCode::REQUEST_TIMEOUT,
            Self::Unavailable { .. } => StatusCode::SERVICE_UNAVAILABLE,
            Self::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// The stable machine-readable code of this error.
    pub fn code(&self) -> &'static str {
        match self {
            Self::BadRequest { code, .. }
            | Self::NotFound { code, .. }
            | Self::Conflict { code, .. }
            | Self::PayloadTooLarge { code, .. }
            | Self::Unprocessable { code, .. }
            | Self::TooManyRequests { code, .. }
            | Self::Unavailable { code, .. } => code,
            Self::Unauthorized { .. } => "unauthorized",
            Self::MethodNotAllowed { .. } => "method_not_allowed",
            Self::UnsupportedMediaType { .. } => "unsupported_media_type",
            Self::RangeNotSatisfiable { .. } => "range_not_satisfiable",
            Self::Timeout { .. } => "request_timeout",
            Self::Internal(_) => "internal_error",
        }
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let status = self.status();
        let code = self.code();
        let detail = match &self {
            Self::Internal(_) => "something went wrong; the server logged the cause".to_owned(),
            other => other.to_string(),
        };
        let problem = Problem::new(status, code, detail);
        let body = serde_json::to_vec(&problem).unwrap_or_default();
        let mut response = (status, body).into_response();
        let headers = response.headers_mut();
        headers.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        match &self {
            Self::Unauthorized { .. } => {
                headers.insert(
                    header::WWW_AUTHENTICATE,
                    HeaderValue::from_static("Bearer realm=\"omomo\""),
                );
            }
            Self::TooManyRequests { retry_after_s, .. } => {
                headers.insert(header::RETRY_AFTER, HeaderValue::from(*retry_after_s));
            }
            Self::RangeNotSatisfiable { size } => {
                if let Ok(v) = HeaderValue::from_str(&format!("bytes */{size}")) {
                    headers.insert(header::CONTENT_RANGE, v);
                }
            }
            _ => {}
        }
        if let Self::Internal(source) = &self {
            let mut chain = source.to_string();
            let mut next = source.source();
            while let Some(cause) = next {
                chain.push_str(": ");
                chain.push_str(&cause.to_string());
                next = cause.source();
            }
            response
                .extensions_mut()
                .insert(InternalCause(Arc::from(chain)));
        }
        response
    }
}

impl From<sqlx::Error> for AppError {
    fn from(err: sqlx::Error) -> Self {
        match err {
            // The database is restarting or unreachable: the client may try
            // again, nothing was lost.
            sqlx::Error::Io(_) | sqlx::Error::PoolTimedOut | sqlx::Error::PoolClosed => {
                Self::Unavailable {
                    code: "database_unavailable",
                    detail: "the database is not reachable right now; try again shortly".into(),
                }
            }
            sqlx::Error::Database(e) if is_transient_database_error(e.code().as_deref()) => {
                Self::Unavailable {
                    code: "database_unavailable",
                    detail: "the database is restarting; try again shortly".into(),
                }
            }
            other => Self::internal(other),
        }
    }
}

/// PostgreSQL SQLSTATEs of a server shutting down or starting up (class 57P)
/// and of lost connections (class 08).
fn is_transient_database_error(code: Option<&str>) -> bool {
    code.is_some_and(|c| c.starts_with("57P") || c.starts_with("08"))
}

impl From<object_store::Error> for AppError {
    fn from(err: object_store::Error) -> Self {
        Self::internal(err)
    }
}

impl From<axum::extract::rejection::JsonRejection> for AppError {
    fn from(rejection: axum::extract::rejection::JsonRejection) -> Self {
        use axum::extract::rejection::JsonRejection as R;
        match rejection {
            R::MissingJsonContentType(_) => Self::UnsupportedMediaType {
                detail: "expected a body with content type application/json".into(),
            },
            R::JsonSyntaxError(e) => Self::bad_request("malformed_json", e.body_text()),
            R::JsonDataError(e) => Self::unprocessable("invalid_request", e.body_text()),
            other if other.status() == StatusCode::PAYLOAD_TOO_LARGE => Self::PayloadTooLarge {
                code: "body_too_large",
                detail: other.body_text(),
            },
            other => Self::bad_request("invalid_body", other.body_text()),
        }
    }
}

impl From<axum::extract::rejection::QueryRejection> for AppError {
    fn from(rejection: axum::extract::rejection::QueryRejection) -> Self {
        Self::bad_request("invalid_query", rejection.body_text())
    }
}

impl From<axum::extract::rejection::PathRejection> for AppError {
    fn from(rejection: axum::extract::rejection::PathRejection) -> Self {
        Self::bad_request("invalid_path", rejection.body_text())
    }
}

impl From<capture_format::InputError> for AppError {
    fn from(err: capture_format::InputError) -> Self {
        use capture_format::InputError as E;
        let detail = err.to_string();
        let too_large = |code| Self::PayloadTooLarge {
            code,
            detail: detail.clone(),
        };
        match err {
            E::UnsafePath { .. } => Self::unprocessable("zip_unsafe_path", detail),
            E::Symlink { .. } => Self::unprocessable("zip_symlink", detail),
            E::CompressionRatio { .. } => Self::unprocessable("zip_bomb", detail),
            E::TooManyEntries { .. } => too_large("zip_too_many_entries"),
            E::EntryTooLarge { .. } => too_large("zip_entry_too_large"),
            E::TotalTooLarge { .. } => too_large("zip_too_large"),
            E::TruncatedZip { .. } => Self::unprocessable("zip_truncated", detail),
            E::InvalidZip { .. } => Self::unprocessable("zip_invalid", detail),
            E::UnsupportedEntry { .. } => Self::unprocessable("zip_unsupported_entry", detail),
            E::Io { .. } => Self::internal(err),
            _ => Self::unprocessable("invalid_input", detail),
        }
    }
}

impl From<capture_format::CaptureError> for AppError {
    fn from(err: capture_format::CaptureError) -> Self {
        use capture_format::{CaptureError as E, MeshError, PoseLogError as P};
        let detail = err.to_string();
        match err {
            E::PoseLog(P::Input(input)) => input.into(),
            E::PoseLog(P::UnknownFormat { .. }) => Self::unprocessable("unknown_format", detail),
            E::PoseLog(P::AmbiguousFormat { .. }) => {
                Self::unprocessable("ambiguous_format", detail)
            }
            E::PoseLog(P::FormatNotFound { .. }) => Self::unprocessable("format_not_found", detail),
            E::PoseLog(P::TrackingNeverInitialised { .. }) => {
                Self::unprocessable("tracking_never_initialised", detail)
            }
            E::PoseLog(P::TimeRunsBackwards { .. }) => {
                Self::unprocessable("time_runs_backwards", detail)
            }
            E::PoseLog(P::NotOrthonormal { .. }) => {
                Self::unprocessable("rotation_not_orthonormal", detail)
            }
            E::PoseLog(P::NoSegment { .. }) => Self::unprocessable("no_usable_frames", detail),
            E::PoseLog(_) => Self::unprocessable("invalid_pose_log", detail),
            E::Mesh(MeshError::UnknownFormat { .. }) => {
                Self::unprocessable("unknown_mesh_format", detail)
            }
            E::Mesh(MeshError::TooManyVertices { .. }) => {
                Self::unprocessable("mesh_too_many_vertices", detail)
            }
            E::Mesh(_) => Self::unprocessable("invalid_mesh", detail),
            E::Offset(_) => Self::unprocessable("invalid_offset", detail),
            E::Gravity { .. } => Self::unprocessable("no_gravity", detail),
            E::Floor { .. } => Self::unprocessable("no_floor", detail),
            E::InvalidOption { .. } => Self::unprocessable("invalid_options", detail),
            E::TooLong { .. } => Self::unprocessable("capture_too_long", detail),
            E::NoFrames { .. } | E::NoUsableSegment { .. } => {
                Self::unprocessable("no_usable_frames", detail)
            }
            _ => Self::unprocessable("invalid_capture", detail),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    async fn body_json(response: Response) -> serde_json::Value {
        let bytes = axum::body::to_bytes(response.into_body(), 1 << 20)
            .await
            .unwrap();
        serde_json::from_slice(&bytes).unwrap()
    }

    #[tokio::test]
    async fn client_errors_are_problem_json_with_code_and_detail() {
        let response =
            AppError::unprocessable("zip_bomb", "entry a.txt expands 1000x").into_response();
        assert_eq!(response.status(), StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(
            response.headers()[header::CONTENT_TYPE],
            "application/problem+json"
        );
        let body = body_json(response).await;
        assert_eq!(body["status"], 422);
        assert_eq!(body["code"], "zip_bomb");
        assert_eq!(body["detail"], "entry a.txt expands 1000x");
        assert_eq!(body["title"], "Unprocessable Entity");
    }

    #[tokio::test]
    async fn internal_errors_hide_the_cause_but_attach_it_for_the_log() {
        let err = std::io::Error::other("disk on fire at /secret/path");
        let response = AppError::internal(err).into_response();
        assert_eq!(response.status(), StatusCode::INTERNAL_SERVER_ERROR);
        let cause = response
            .extensions()
            .get::<InternalCause>()
            .cloned()
            .unwrap();
        assert!(cause.0.contains("disk on fire"));
        let body = body_json(response).await;
        assert_eq!(body["code"], "internal_error");
        assert!(!body.to_string().contains("secret"));
    }

    #[tokio::test]
    async fn rate_limit_and_range_errors_carry_their_headers() {
        let response = AppError::TooManyRequests {
            code: "queue_full",
            detail: "16 jobs queued".into(),
            retry_after_s: 30,
        }
        .into_response();
        assert_eq!(response.headers()[header::RETRY_AFTER], "30");
        let response = AppError::RangeNotSatisfiable { size: 10 }.into_response();
        assert_eq!(response.headers()[header::CONTENT_RANGE], "bytes */10");
        let response = AppError::Unauthorized {
            detail: "no token".into(),
        }
        .into_response();
        assert!(response.headers().contains_key(header::WWW_AUTHENTICATE));
    }
}
