//! One module per subcommand, each a thin layer over library functions.

use std::path::{Path, PathBuf};

pub mod data;
pub mod eval;
pub mod import;
pub mod inspect;
pub mod serve;
pub mod synth;
pub mod token;
pub mod train;

/// `models/default` relative to the working directory if it exists there,
/// else next to the workspace the binary was built in (found from the
/// binary's path, then from the crate's source directory).
pub fn default_model_dir(relative: &Path) -> PathBuf {
    if relative.exists() {
        return relative.to_path_buf();
    }
    let from_exe = std::env::current_exe().ok().and_then(|exe| {
        exe.ancestors()
            .map(|dir| dir.join(relative))
            .find(|candidate| candidate.exists())
    });
    from_exe.unwrap_or_else(|| {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(relative)
    })
}
