//! OMOMO — object-motion-guided human motion synthesis (Li, Wu, Liu,
//! SIGGRAPH Asia 2023) on burn.
//!
//! Data flow: an [`capture_format::ObjectTrack`] and
//! [`capture_format::ObjectMesh`] → BPS features of the moving mesh
//! ([`bps`]) → stage-1 diffusion predicts the two palm trajectories →
//! contact constraints pin palms to the object ([`contact`]) → stage-2
//! diffusion predicts the full body → [`motion_format::HumanMotion`].
//! Long captures are cut into overlapping 120-frame windows and stitched
//! ([`windows`]).
//!
//! This crate knows nothing of HTTP, databases or files on disk, except a
//! model bundle at a path it is given.

pub mod bps;
pub mod bundle;
pub mod canon;
pub mod contact;
pub mod data;
pub mod denoiser;
pub mod eval;
pub mod import;
pub mod matmul;
pub mod normalize;
pub mod pipeline;
pub mod rng;
pub mod sampler;
pub mod schedule;
pub mod train;
pub mod windows;
