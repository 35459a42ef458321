//! Request middleware: observation (tracing span, metrics, logging of 5xx
//! causes) and the per-route time limit.

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::{MatchedPath, Request, State};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tracing::Instrument;

use crate::error::{AppError, InternalCause};
use crate::metrics::Metrics;

/// Wraps every request in a span, records its latency and status under its
/// route template, and logs the cause of any 5xx answer.
pub async fn observe(State(metrics): State<Arc<Metrics>>, req: Request, next: Next) -> Response {
    let method = req.method().clone();
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map(|p| p.as_str().to_owned())
        .unwrap_or_else(|| "unmatched".to_owned());
    let span = tracing::info_span!("http", %method, route = %route);
    let start = Instant::now();
    let response = next.run(req).instrument(span).await;
    let elapsed = start.elapsed();
    let status = response.status();
    metrics.record_http(method.as_str(), &route, status.as_u16(), elapsed);
    if let Some(cause) = response.extensions().get::<InternalCause>() {
        tracing::error!(%method, route = %route, status = status.as_u16(), cause = %cause.0, "request failed");
    } else {
        tracing::debug!(%method, route = %route, status = status.as_u16(), ?elapsed, "request");
    }
    response
}

/// Answers 408 when the handler takes longer than the limit.
pub async fn time_limit(State(limit): State<Duration>, req: Request, next: Next) -> Response {
    match tokio::time::timeout(limit, next.run(req)).await {
        Ok(response) => response,
        Err(_) => AppError::Timeout {
            limit_s: limit.as_secs(),
        }
        .into_response(),
    }
}
