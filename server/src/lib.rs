//! The omomo capture server: an HTTP API over a durable job queue that
//! turns uploaded ARKit pose logs and object meshes into synthesized human
//! motion files.
//!
//! This is the only crate of the workspace with HTTP, a database or an
//! async runtime. Its parts:
//!
//! - [`routes`]: the axum router ([`routes::app`]) and its OpenAPI document
//!   ([`routes::openapi`]). Handlers are thin: extract, call one service
//!   method, map the result.
//! - [`captures`] and [`jobs`]: the services behind the handlers; [`jobs`]
//!   also holds the apalis queue, the executor that runs a job, and the
//!   [`jobs::runner::JobRunner`] seam to the model.
//! - [`synthesis`]: the production runner (OMOMO + motion-format writers).
//! - [`db`] (SQLite, one file), [`store`] (object_store), [`auth`] (bearer
//!   tokens → tenants), [`metrics`] (Prometheus text), [`error`] (one
//!   [`AppError`], RFC 7807 responses), [`api`] (wire types).
//! - [`web`]: the browser app's static files at `/` (when configured).
//! - [`server`]: [`Server::start`] wires it all from a [`ServerConfig`].
//!
//! ```no_run
//! # async fn run() -> Result<(), Box<dyn std::error::Error>> {
//! use std::sync::Arc;
//! use server::{Server, ServerConfig, synthesis::OmomoRunner};
//!
//! let config = ServerConfig::default();
//! let runner = Arc::new(OmomoRunner::new(&config.model_dir));
//! let server = Server::start(config.clone(), runner).await?;
//! let listener = tokio::net::TcpListener::bind(config.addr).await?;
//! server.serve(listener, async { let _ = tokio::signal::ctrl_c().await; }).await?;
//! # Ok(()) }
//! ```
#![deny(missing_docs)]

pub mod api;
pub mod auth;
pub mod captures;
pub mod config;
pub mod db;
pub mod downloads;
pub mod error;
pub mod jobs;
pub mod metrics;
pub mod middleware;
pub mod routes;
pub mod server;
pub mod store;
pub mod synthesis;
pub mod web;

pub use config::ServerConfig;
pub use error::AppError;
pub use routes::{app, openapi};
pub use server::{AppState, Server, StartError};
