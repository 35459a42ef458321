//! A virtual set of input files, so that a single uploaded file, an export
//! folder and a `.zip` / `.r3d` archive all look alike to the parsers.
//!
//! This module owns the only file-system and archive access of the pose-log
//! side of the crate, and with it the safety rules for untrusted archives:
//!
//! - entry names are checked before anything is read: `..` components,
//!   absolute paths, drive letters (`C:`), backslash traversal and NUL bytes
//!   reject the whole archive ([`InputError::UnsafePath`]), and so do symlink
//!   entries ([`InputError::Symlink`]);
//! - zip bombs are caught twice: from the declared sizes in the central
//!   directory, and from the bytes actually inflated, which are read through a
//!   capped reader (never more than the limit plus one byte);
//! - a truncated archive gives [`InputError::TruncatedZip`].
//!
//! Only entries whose names a pose-log format could use are read (see
//! [`is_pose_log_candidate`]); media such as `rgbd/*.jpg`, `*.mp4`, depth and
//! confidence images are counted in [`InputFiles::skipped`] but never
//! inflated, so a 1 GB Record3D upload costs a central-directory scan plus a
//! few kilobytes of JSON.

mod archive;

use std::fs;
use std::io::{self, Read, Seek};
use std::path::Path;

use archive::read_zip;

/// Limits applied to directories and archives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ZipLimits {
    /// Most entries an archive (or files a directory tree) may hold.
    pub max_entries: usize,
    /// Largest single entry that is read, bytes (declared and actual).
    pub max_entry_bytes: u64,
    /// Largest total of the entries read, bytes.
    pub max_total_bytes: u64,
    /// Largest inflated / compressed size ratio for an entry above 1 MiB.
    pub max_ratio: u64,
}

impl Default for ZipLimits {
    fn default() -> Self {
        Self {
            max_entries: 20_000,
            max_entry_bytes: 512 * 1024 * 1024,
            max_total_bytes: 2 * 1024 * 1024 * 1024,
            max_ratio: 200,
        }
    }
}

/// One file of an input set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputFile {
    /// Relative path, `/`-separated (the entry name in an archive, the path
    /// below the directory, or the bare file name).
    pub path: String,
    /// The file's bytes.
    pub bytes: Vec<u8>,
}

impl InputFile {
    /// The last path component.
    pub fn file_name(&self) -> &str {
        self.path.rsplit('/').next().unwrap_or(&self.path)
    }

    /// The directory part of the path (`""` for a top-level file).
    pub fn dir(&self) -> &str {
        self.path.rsplit_once('/').map_or("", |(dir, _)| dir)
    }
}

/// The files of one upload, sorted by path.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct InputFiles {
    /// The files that were read, sorted by path.
    pub files: Vec<InputFile>,
    /// Paths that were seen but not read (media the parsers do not need,
    /// files over [`ZipLimits::max_entry_bytes`] in a directory), sorted.
    pub skipped: Vec<String>,
}

/// Why an input could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum InputError {
    /// The file or directory could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The path that failed.
        path: String,
        /// The operating-system error.
        source: io::Error,
    },
    /// The archive ends early (an interrupted upload or download).
    #[error("zip archive {name} is truncated: {detail}")]
    TruncatedZip {
        /// The archive's name.
        name: String,
        /// What the zip reader reported.
        detail: String,
    },
    /// The bytes start like a zip archive but are not a readable one.
    #[error("zip archive {name} is invalid: {detail}")]
    InvalidZip {
        /// The archive's name.
        name: String,
        /// What the zip reader reported.
        detail: String,
    },
    /// An entry name escapes the archive (`..`, absolute path, drive letter).
    #[error("zip entry name {entry:?} is unsafe: expected a relative path without '..'")]
    UnsafePath {
        /// The entry name as stored.
        entry: String,
    },
    /// The archive holds a symbolic link.
    #[error("zip entry {entry:?} is a symbolic link, which uploads may not contain")]
    Symlink {
        /// The entry name.
        entry: String,
    },
    /// More entries than [`ZipLimits::max_entries`].
    #[error("{name} holds {found} entries, more than the limit of {max}")]
    TooManyEntries {
        /// The archive or directory.
        name: String,
        /// Entries found (at least).
        found: usize,
        /// The limit.
        max: usize,
    },
    /// An entry (or a single input file) is larger than
    /// [`ZipLimits::max_entry_bytes`].
    #[error("{entry} is {size} bytes, more than the limit of {max}")]
    EntryTooLarge {
        /// The entry or file.
        entry: String,
        /// Declared or actual size, bytes (at least).
        size: u64,
        /// The limit.
        max: u64,
    },
    /// The entries to read add up to more than [`ZipLimits::max_total_bytes`].
    #[error("{name} needs {total} bytes in all, more than the limit of {max}")]
    TotalTooLarge {
        /// The archive or directory.
        name: String,
        /// Total bytes (at least).
        total: u64,
        /// The limit.
        max: u64,
    },
    /// An entry inflates far more than real data does: a zip bomb.
    #[error("zip entry {entry} inflates {ratio}x, more than the limit of {max}x (zip bomb)")]
    CompressionRatio {
        /// The entry name.
        entry: String,
        /// Inflated / compressed size.
        ratio: u64,
        /// The limit.
        max: u64,
    },
    /// An entry uses a feature the reader does not support (encryption, an
    /// unknown compression method).
    #[error("zip entry {entry} cannot be read: {detail}")]
    UnsupportedEntry {
        /// The entry name.
        entry: String,
        /// What is unsupported.
        detail: String,
    },
}

/// Whether a pose-log parser could use a file of this name: tables, JSON,
/// JSON Lines and Record3D's extension-less `metadata`. Everything else
/// (images, video, depth, meshes, audio) is skipped without being read.
pub fn is_pose_log_candidate(path: &str) -> bool {
    let name = path.rsplit('/').next().unwrap_or(path).to_ascii_lowercase();
    if name == "metadata" {
        return true;
    }
    match name.rsplit_once('.') {
        Some((_, ext)) => matches!(ext, "csv" | "txt" | "json" | "jsonl" | "ndjson"),
        None => false,
    }
}

const ZIP_MAGIC: &[u8; 4] = b"PK\x03\x04";
const EMPTY_ZIP_MAGIC: &[u8; 4] = b"PK\x05\x06";

fn looks_like_zip(head: &[u8]) -> bool {
    head.starts_with(ZIP_MAGIC) || head.starts_with(EMPTY_ZIP_MAGIC)
}

impl InputFiles {
    /// Wraps files given in memory (sorted here).
    pub fn from_files(mut files: Vec<InputFile>) -> Self {
        files.sort_by(|a, b| a.path.cmp(&b.path));
        Self {
            files,
            skipped: Vec::new(),
        }
    }

    /// Reads a file, a directory (recursively; symlinks are not followed) or
    /// an archive (`.zip`, `.r3d`, recognised by its magic bytes), keeping
    /// the files [`is_pose_log_candidate`] accepts.
    pub fn from_path(path: &Path, limits: &ZipLimits) -> Result<Self, InputError> {
        Self::from_path_filtered(path, limits, &is_pose_log_candidate)
    }

    /// [`InputFiles::from_path`] with a caller-chosen filter on relative paths
    /// (for example to also read a mesh from the same upload).
    pub fn from_path_filtered(
        path: &Path,
        limits: &ZipLimits,
        keep: &dyn Fn(&str) -> bool,
    ) -> Result<Self, InputError> {
        let shown = path.display().to_string();
        let io_err = |source| InputError::Io {
            path: shown.clone(),
            source,
        };
        let meta = fs::metadata(path).map_err(io_err)?;
        if meta.is_dir() {
            let mut set = Self::default();
            let mut total = 0u64;
            let mut seen = 0usize;
            walk_dir(path, "", limits, keep, &mut set, &mut total, &mut seen)?;
            set.files.sort_by(|a, b| a.path.cmp(&b.path));
            set.skipped.sort();
            return Ok(set);
        }
        let name = path
            .file_name()
            .map_or_else(|| shown.clone(), |n| n.to_string_lossy().into_owned());
        let mut file = fs::File::open(path).map_err(io_err)?;
        let mut head = [0u8; 4];
        let head_len = read_head(&mut file, &mut head).map_err(io_err)?;
        if looks_like_zip(&head[..head_len]) {
            file.rewind().map_err(io_err)?;
            return read_zip(file, &name, limits, keep);
        }
        if meta.len() > limits.max_entry_bytes {
            return Err(InputError::EntryTooLarge {
                entry: name,
                size: meta.len(),
                max: limits.max_entry_bytes,
            });
        }
        let bytes = fs::read(path).map_err(io_err)?;
        Ok(Self::from_files(vec![InputFile { path: name, bytes }]))
    }

    /// Wraps uploaded bytes: a zip archive (magic `PK\x03\x04`) is opened in
    /// memory, anything else becomes a single file called `name` (its last
    /// path component).
    pub fn from_bytes(name: &str, bytes: Vec<u8>, limits: &ZipLimits) -> Result<Self, InputError> {
        Self::from_bytes_filtered(name, bytes, limits, &is_pose_log_candidate)
    }

    /// [`InputFiles::from_bytes`] with a caller-chosen filter on entry paths
    /// (a single non-archive file is always kept).
    pub fn from_bytes_filtered(
        name: &str,
        bytes: Vec<u8>,
        limits: &ZipLimits,
        keep: &dyn Fn(&str) -> bool,
    ) -> Result<Self, InputError> {
        let base = match name.rsplit(['/', '\\']).next() {
            Some(base) if !base.is_empty() => base.to_string(),
            _ => "upload".to_string(),
        };
        if looks_like_zip(&bytes) {
            return read_zip(io::Cursor::new(bytes), &base, limits, keep);
        }
        if bytes.len() as u64 > limits.max_entry_bytes {
            return Err(InputError::EntryTooLarge {
                entry: base,
                size: bytes.len() as u64,
                max: limits.max_entry_bytes,
            });
        }
        Ok(Self::from_files(vec![InputFile { path: base, bytes }]))
    }

    /// The file at exactly this path.
    pub fn get(&self, path: &str) -> Option<&InputFile> {
        self.files
            .binary_search_by(|f| f.path.as_str().cmp(path))
            .ok()
            .map(|i| &self.files[i])
    }

    /// The paths of all files, for error messages.
    pub fn paths(&self) -> Vec<String> {
        self.files.iter().map(|f| f.path.clone()).collect()
    }
}

fn read_head(file: &mut fs::File, head: &mut [u8; 4]) -> io::Result<usize> {
    let mut filled = 0;
    while filled < head.len() {
        let n = file.read(&mut head[filled..])?;
        if n == 0 {
            break;
        }
        filled += n;
    }
    Ok(filled)
}

fn walk_dir(
    dir: &Path,
    prefix: &str,
    limits: &ZipLimits,
    keep: &dyn Fn(&str) -> bool,
    set: &mut InputFiles,
    total: &mut u64,
    seen: &mut usize,
) -> Result<(), InputError> {
    let io_err = |source| InputError::Io {
        path: dir.display().to_string(),
        source,
    };
    let mut entries = fs::read_dir(dir)
        .map_err(io_err)?
        .collect::<Result<Vec<_>, _>>()
        .map_err(io_err)?;
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        *seen += 1;
        if *seen > limits.max_entries {
            return Err(InputError::TooManyEntries {
                name: dir.display().to_string(),
                found: *seen,
                max: limits.max_entries,
            });
        }
        let name = entry.file_name().to_string_lossy().into_owned();
        let rel = if prefix.is_empty() {
            name
        } else {
            format!("{prefix}/{name}")
        };
        // `file_type` does not follow symlinks, so links are neither walked
        // nor read.
        let kind = entry.file_type().map_err(io_err)?;
        if kind.is_dir() {
            walk_dir(&entry.path(), &rel, limits, keep, set, total, seen)?;
            continue;
        }
        if !kind.is_file() || !keep(&rel) {
            set.skipped.push(rel);
            continue;
        }
        let size = entry.metadata().map_err(io_err)?.len();
        if size > limits.max_entry_bytes {
            set.skipped.push(rel);
            continue;
        }
        *total += size;
        if *total > limits.max_total_bytes {
            return Err(InputError::TotalTooLarge {
                name: dir.display().to_string(),
                total: *total,
                max: limits.max_total_bytes,
            });
        }
        let bytes = fs::read(entry.path()).map_err(|source| InputError::Io {
            path: entry.path().display().to_string(),
            source,
        })?;
        set.files.push(InputFile { path: rel, bytes });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_are_tables_and_json() {
        assert!(is_pose_log_candidate("x/odometry.csv"));
        assert!(is_pose_log_candidate("metadata"));
        assert!(is_pose_log_candidate("a/Frames.TXT"));
        assert!(!is_pose_log_candidate("rgbd/0.jpg"));
        assert!(!is_pose_log_candidate("rgb.mp4"));
        assert!(!is_pose_log_candidate("rgbd/0.depth"));
        assert!(!is_pose_log_candidate("depth/000001.png"));
    }
}
