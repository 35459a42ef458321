//! One module per subcommand, each a thin layer over library functions.

use std::path::{Path, PathBuf};

pub mod data;
pub mod eval;
pub mod healthcheck;
pub mod import;
pub mod inspect;
pub mod serve;
pub mod synth;
pub mod token;
pub mod train;
pub mod worker;

/// The model bundle at `relative` (normally `models/default`) of this
/// checkout, found as the web app is ([`server::web::checkout_path`]).
pub fn default_model_dir(relative: &Path) -> PathBuf {
    server::web::checkout_path(relative, Path::exists)
}
