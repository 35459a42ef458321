//! Wire types: the JSON the API reads and writes, with their OpenAPI
//! schemas.
//!
//! These are the only serialisable shapes the server exposes. They are built
//! by hand from domain and database types (domain types in `capture-format`
//! and `omomo` never derive `Serialize`), so a change inside a crate can not
//! silently change the API.

pub mod captures;
pub mod jobs;

use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

pub use captures::{
    CameraAxesName, CaptureOptionsBody, CaptureResponse, CaptureUploadForm, MeshUnitName,
    MeshUpAxis, UploadedFile,
};
pub use jobs::{
    ContactModeName, CreateJobRequest, JobError, JobList, JobListQuery, JobParameters, JobProgress,
    JobResponse, JobState, OutputFormat, OutputLink, OutputQuery, SamplerName,
};

/// An RFC 7807 problem document; every error response has this body and
/// the content type `application/problem+json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Problem {
    /// A URN naming the problem kind: `urn:omomo:problem:<code>`.
    #[serde(rename = "type")]
    pub type_uri: String,
    /// The HTTP reason phrase.
    pub title: String,
    /// The HTTP status code.
    pub status: u16,
    /// What went wrong, for people.
    pub detail: String,
    /// Stable machine-readable code (snake_case); clients switch on this.
    pub code: String,
}

impl Problem {
    /// A problem for `status` with a stable `code`.
    pub fn new(status: StatusCode, code: &str, detail: String) -> Self {
        Self {
            type_uri: format!("urn:omomo:problem:{code}"),
            title: status.canonical_reason().unwrap_or("Error").to_owned(),
            status: status.as_u16(),
            detail,
            code: code.to_owned(),
        }
    }
}

/// Answer of `/healthz` and `/readyz`.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct Health {
    /// `ok`, or `not_ready`.
    pub status: String,
    /// One line per check (`database: ok`, `model default: ...`).
    pub checks: Vec<String>,
}
