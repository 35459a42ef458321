//! The router: every route, its middleware and its OpenAPI description.
//! [`app`] is the whole HTTP surface; [`openapi`] is its document (also
//! served at `/openapi.json`, and checked against `server/openapi.json` by
//! a test).

pub mod captures;
pub mod extract;
pub mod jobs;
pub mod ops;

use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::middleware::from_fn_with_state;
use axum::response::IntoResponse;
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};
use utoipa::{Modify, OpenApi};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use crate::AppState;
use crate::config::LimitsConfig;
use crate::error::AppError;
use crate::middleware;

/// Largest JSON body of the non-upload routes, bytes.
const JSON_BODY_LIMIT: usize = 64 << 10;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "omomo",
        description = "Object motion in, full-body human motion out: upload an ARKit pose log and \
                       the object's mesh, queue a synthesis job, download JSON, GLB, BVH or npz. \
                       Errors are RFC 7807 problem+json documents with a stable `code`.",
        license(name = "MIT OR Apache-2.0")
    ),
    modifiers(&BearerAuth),
    tags(
        (name = "captures", description = "Uploaded pose logs and meshes"),
        (name = "jobs", description = "Synthesis jobs, their progress and outputs"),
        (name = "ops", description = "Health, readiness, metrics")
    )
)]
struct ApiDoc;

struct BearerAuth;

impl Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)),
        );
    }
}

/// The routes with their per-group limits, before state is attached.
fn routes(limits: &LimitsConfig) -> OpenApiRouter<AppState> {
    let uploads = OpenApiRouter::new()
        .routes(routes!(captures::create_capture))
        .layer(DefaultBodyLimit::max(limits.max_upload_bytes as usize))
        .layer(from_fn_with_state(
            limits.upload_timeout(),
            middleware::time_limit,
        ));
    let api = OpenApiRouter::new()
        .routes(routes!(captures::get_capture, captures::delete_capture))
        .routes(routes!(jobs::create_job, jobs::list_jobs))
        .routes(routes!(jobs::get_job))
        .routes(routes!(jobs::cancel_job))
        .routes(routes!(jobs::job_events))
        .routes(routes!(jobs::get_output))
        .layer(DefaultBodyLimit::max(JSON_BODY_LIMIT))
        .layer(from_fn_with_state(
            limits.request_timeout(),
            middleware::time_limit,
        ));
    let ops = OpenApiRouter::new()
        .routes(routes!(ops::healthz))
        .routes(routes!(ops::readyz))
        .routes(routes!(ops::metrics))
        .layer(from_fn_with_state(
            Duration::from_secs(10),
            middleware::time_limit,
        ));
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(uploads)
        .merge(api)
        .merge(ops)
}

/// The OpenAPI document of the API.
pub fn openapi() -> utoipa::openapi::OpenApi {
    routes(&LimitsConfig::default()).split_for_parts().1
}

/// A worker node's HTTP surface: `/healthz`, `/readyz` and `/metrics` only.
pub fn ops_app(state: AppState) -> Router {
    let metrics = state.metrics.clone();
    let (router, _) = OpenApiRouter::<AppState>::new()
        .routes(routes!(ops::healthz))
        .routes(routes!(ops::readyz))
        .routes(routes!(ops::metrics))
        .layer(from_fn_with_state(
            Duration::from_secs(10),
            middleware::time_limit,
        ))
        .split_for_parts();
    router
        .fallback(|| async {
            AppError::not_found(
                "route_not_found",
                "this is a worker node: it serves /healthz, /readyz and /metrics only",
            )
            .into_response()
        })
        .layer(from_fn_with_state(metrics, middleware::observe))
        .with_state(state)
}

/// The whole HTTP surface over `state`.
pub fn app(state: AppState) -> Router {
    let (router, doc) = routes(&state.config.limits).split_for_parts();
    let doc = Arc::new(doc.to_pretty_json().unwrap_or_default());
    let metrics = state.metrics.clone();
    let router = match &state.config.web_dir {
        Some(dir) => router.merge(crate::web::router(dir.clone())),
        None => router,
    };
    router
        .route(
            "/openapi.json",
            axum::routing::get(move || {
                let doc = doc.clone();
                async move {
                    (
                        [(axum::http::header::CONTENT_TYPE, "application/json")],
                        (*doc).clone(),
                    )
                }
            }),
        )
        .fallback(|| async {
            AppError::not_found("route_not_found", "no such route").into_response()
        })
        .method_not_allowed_fallback(|| async {
            AppError::MethodNotAllowed {
                detail: "this route does not take that method".into(),
            }
            .into_response()
        })
        .layer(from_fn_with_state(metrics, middleware::observe))
        .with_state(state)
}
