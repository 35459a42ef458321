//! Operational endpoints: liveness, readiness, metrics, the OpenAPI
//! document. None needs a token.

use axum::Json;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;

use crate::AppState;
use crate::api::Health;
use crate::error::AppError;
use crate::jobs::rows;
use crate::metrics::QueueGauges;

/// Liveness: the process answers.
#[utoipa::path(get, path = "/healthz", tag = "ops",
    responses((status = 200, description = "Alive", body = Health)))]
pub async fn healthz() -> Json<Health> {
    Json(Health {
        status: "ok".into(),
        checks: Vec::new(),
    })
}

/// Readiness: the database answers, the object store takes writes and the
/// model is loadable.
#[utoipa::path(get, path = "/readyz", tag = "ops",
    responses(
        (status = 200, description = "Ready", body = Health),
        (status = 503, description = "Not ready; `checks` says what is missing", body = Health),
    ))]
pub async fn readyz(State(state): State<AppState>) -> (StatusCode, Json<Health>) {
    let mut checks = Vec::new();
    let mut ready = true;
    let mut check = |result: Result<String, String>| match result {
        Ok(line) => checks.push(line),
        Err(line) => {
            ready = false;
            checks.push(line);
        }
    };
    check(
        state
            .db
            .ping()
            .await
            .map(|_| format!("database: ok ({})", state.db.backend()))
            .map_err(|e| format!("database: {e}")),
    );
    check(
        state
            .store
            .probe()
            .await
            .map(|_| "object store: ok".into())
            .map_err(|e| format!("object store: {e}")),
    );
    for line in state.runner.readiness() {
        check(line);
    }
    let status = if ready { "ok" } else { "not_ready" };
    let code = if ready {
        StatusCode::OK
    } else {
        StatusCode::SERVICE_UNAVAILABLE
    };
    (
        code,
        Json(Health {
            status: status.into(),
            checks,
        }),
    )
}

/// Prometheus metrics (text exposition format 0.0.4).
#[utoipa::path(get, path = "/metrics", tag = "ops",
    responses((status = 200, description = "Metrics", content_type = "text/plain", body = String)))]
pub async fn metrics(State(state): State<AppState>) -> Result<impl IntoResponse, AppError> {
    let gauges = QueueGauges {
        jobs_by_state: rows::counts_by_state(&state.db).await?,
    };
    Ok((
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        state.metrics.render(&gauges),
    ))
}
