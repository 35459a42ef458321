//! Reading a zip archive safely: every entry name and declared size is
//! checked before anything is inflated, and inflation goes through a capped
//! reader (see the [`crate::input`] module docs).

use std::io::{self, Read, Seek};

use super::{InputError, InputFile, InputFiles, ZipLimits};

/// Entries smaller than this are never rejected for their compression ratio
/// (small, repetitive JSON compresses well and cannot hurt).
const RATIO_CHECK_MIN_BYTES: u64 = 1024 * 1024;

/// Checks an entry name and returns it `/`-separated, or `None` when unsafe.
fn safe_entry_path(raw: &str) -> Option<String> {
    if raw.contains('\0') {
        return None;
    }
    let normalised = raw.replace('\\', "/");
    if normalised.starts_with('/') {
        return None;
    }
    let bytes = normalised.as_bytes();
    if bytes.len() >= 2 && bytes[1] == b':' && bytes[0].is_ascii_alphabetic() {
        return None;
    }
    let mut parts = Vec::new();
    for part in normalised.split('/') {
        match part {
            ".." => return None,
            "" | "." => {}
            other => parts.push(other),
        }
    }
    Some(parts.join("/"))
}

fn zip_error(name: &str, err: zip::result::ZipError) -> InputError {
    use zip::result::ZipError;
    match err {
        ZipError::Io(e) if e.kind() == io::ErrorKind::UnexpectedEof => InputError::TruncatedZip {
            name: name.to_string(),
            detail: e.to_string(),
        },
        ZipError::Io(e) => InputError::Io {
            path: name.to_string(),
            source: e,
        },
        // The end-of-central-directory record is the last thing in a zip, so
        // a cut-off upload fails here first.
        ZipError::InvalidArchive(msg)
            if msg.contains("central directory") || msg.contains("EOCD") =>
        {
            InputError::TruncatedZip {
                name: name.to_string(),
                detail: msg.into_owned(),
            }
        }
        other => InputError::InvalidZip {
            name: name.to_string(),
            detail: other.to_string(),
        },
    }
}

struct PlannedEntry {
    index: usize,
    path: String,
    size: u64,
    compressed: u64,
}

pub(super) fn read_zip<R: Read + Seek>(
    reader: R,
    name: &str,
    limits: &ZipLimits,
    keep: &dyn Fn(&str) -> bool,
) -> Result<InputFiles, InputError> {
    let mut archive = zip::ZipArchive::new(reader).map_err(|e| zip_error(name, e))?;
    if archive.len() > limits.max_entries {
        return Err(InputError::TooManyEntries {
            name: name.to_string(),
            found: archive.len(),
            max: limits.max_entries,
        });
    }
    // Pass 1: check every name and the declared sizes before inflating
    // anything.
    let mut set = InputFiles::default();
    let mut planned = Vec::new();
    let mut declared_total = 0u64;
    for index in 0..archive.len() {
        let entry = archive
            .by_index_raw(index)
            .map_err(|e| zip_error(name, e))?;
        let raw_name = entry.name().to_string();
        let path = safe_entry_path(&raw_name).ok_or(InputError::UnsafePath {
            entry: raw_name.clone(),
        })?;
        if entry.is_symlink() {
            return Err(InputError::Symlink { entry: raw_name });
        }
        if entry.is_dir() || path.is_empty() {
            continue;
        }
        if !keep(&path) {
            set.skipped.push(path);
            continue;
        }
        let (size, compressed) = (entry.size(), entry.compressed_size());
        check_entry_size(&path, size, compressed, limits)?;
        declared_total = declared_total.saturating_add(size);
        if declared_total > limits.max_total_bytes {
            return Err(InputError::TotalTooLarge {
                name: name.to_string(),
                total: declared_total,
                max: limits.max_total_bytes,
            });
        }
        planned.push(PlannedEntry {
            index,
            path,
            size,
            compressed,
        });
    }
    // Pass 2: inflate through a capped reader, so a lying header cannot make
    // us allocate more than the limits.
    let mut actual_total = 0u64;
    for plan in planned {
        let mut entry = archive.by_index(plan.index).map_err(|e| match e {
            zip::result::ZipError::UnsupportedArchive(detail) => InputError::UnsupportedEntry {
                entry: plan.path.clone(),
                detail: detail.to_string(),
            },
            other => zip_error(name, other),
        })?;
        let remaining = limits.max_total_bytes.saturating_sub(actual_total);
        let cap = limits.max_entry_bytes.min(remaining);
        let mut bytes = Vec::with_capacity(plan.size.min(cap).min(1 << 24) as usize);
        (&mut entry)
            .take(cap.saturating_add(1))
            .read_to_end(&mut bytes)
            .map_err(|e| match e.kind() {
                io::ErrorKind::UnexpectedEof => InputError::TruncatedZip {
                    name: name.to_string(),
                    detail: format!("entry {}: {e}", plan.path),
                },
                _ => InputError::InvalidZip {
                    name: name.to_string(),
                    detail: format!("entry {}: {e}", plan.path),
                },
            })?;
        let actual = bytes.len() as u64;
        if actual > cap {
            return Err(if actual > limits.max_entry_bytes {
                InputError::EntryTooLarge {
                    entry: plan.path,
                    size: actual,
                    max: limits.max_entry_bytes,
                }
            } else {
                InputError::TotalTooLarge {
                    name: name.to_string(),
                    total: actual_total + actual,
                    max: limits.max_total_bytes,
                }
            });
        }
        check_entry_size(&plan.path, actual, plan.compressed, limits)?;
        actual_total += actual;
        set.files.push(InputFile {
            path: plan.path,
            bytes,
        });
    }
    set.files.sort_by(|a, b| a.path.cmp(&b.path));
    set.skipped.sort();
    Ok(set)
}

fn check_entry_size(
    path: &str,
    size: u64,
    compressed: u64,
    limits: &ZipLimits,
) -> Result<(), InputError> {
    if size > limits.max_entry_bytes {
        return Err(InputError::EntryTooLarge {
            entry: path.to_string(),
            size,
            max: limits.max_entry_bytes,
        });
    }
    if size >= RATIO_CHECK_MIN_BYTES {
        let ratio = size / compressed.max(1);
        if ratio > limits.max_ratio {
            return Err(InputError::CompressionRatio {
                entry: path.to_string(),
                ratio,
                max: limits.max_ratio,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entry_names_are_checked() {
        assert_eq!(safe_entry_path("a/b.csv").as_deref(), Some("a/b.csv"));
        assert_eq!(safe_entry_path("./a//b.csv").as_deref(), Some("a/b.csv"));
        assert_eq!(safe_entry_path("a\\b.csv").as_deref(), Some("a/b.csv"));
        for bad in [
            "../x",
            "a/../../x",
            "/etc/passwd",
            "C:\\x",
            "c:/x",
            "..\\x",
            "a\0b",
        ] {
            assert_eq!(safe_entry_path(bad), None, "{bad}");
        }
    }
}
