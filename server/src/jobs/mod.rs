//! Jobs: validation ([`spec`]), the service the handlers call
//! ([`service`]), the durable apalis queue ([`queue`]), the executor that
//! runs one job ([`executor`]), the in-memory registry of running jobs
//! ([`live`]), SSE streams ([`events`]), table access ([`rows`]), and the
//! [`runner::JobRunner`] seam to the model.

pub mod events;
pub mod executor;
pub mod live;
pub mod queue;
pub mod rows;
pub mod runner;
pub mod service;
pub mod spec;

#[cfg(test)]
mod tests;
