//! Content-based format detection: which file of an input holds the pose
//! log, and in which format. File names only break ties between files whose
//! content fits.

use serde_json::Value;

use super::text::{Delimiter, data_lines, detect_delimiter, split_fields};
use super::{PoseLogError, PoseLogFormat};
use crate::input::{InputFile, InputFiles};

/// The one key detection needs from a JSON document (the rest is skipped
/// without being built).
#[derive(serde::Deserialize)]
struct Probe {
    format: Option<String>,
}

/// A file (or folder) whose content fits a format.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Candidate {
    format: PoseLogFormat,
    /// The file, or for per-frame formats the folder (`.` for the root).
    file: String,
    /// The name is the format's canonical one.
    named: bool,
}

/// Rows looked at per text file.
const SKETCH_ROWS: usize = 20;

/// The root folder's name in candidates and reports.
pub(crate) const ROOT_DIR: &str = ".";

/// A folder's label (`.` for the root).
pub(crate) fn dir_label(dir: &str) -> String {
    if dir.is_empty() {
        ROOT_DIR.to_string()
    } else {
        dir.to_string()
    }
}

/// The files directly inside a labelled folder.
pub(crate) fn files_in<'a>(
    input: &'a InputFiles,
    dir: &str,
) -> impl Iterator<Item = &'a InputFile> {
    let dir = if dir == ROOT_DIR { "" } else { dir };
    let dir = dir.to_string();
    input.files.iter().filter(move |f| f.dir() == dir)
}

/// Text sniffing looks at no more than this many leading bytes.
const SNIFF_BYTES: usize = 64 * 1024;

fn is_blank(bytes: &[u8]) -> bool {
    bytes.iter().all(u8::is_ascii_whitespace)
}

/// The first rows of a text table.
struct Sketch {
    delimiter: Delimiter,
    header: Option<Vec<String>>,
    /// Parsed fields of the first data rows (`None` where not a number).
    rows: Vec<Vec<Option<f64>>>,
    /// The most common field count among them.
    columns: usize,
}

fn sketch(text: &str) -> Option<Sketch> {
    let mut lines = data_lines(text).take(SKETCH_ROWS + 1).peekable();
    let (_, first) = *lines.peek()?;
    let mut fields = Vec::new();
    split_fields(first, detect_delimiter(first), &mut fields);
    let header = fields
        .iter()
        .any(|f| f.parse::<f64>().is_err())
        .then(|| fields.iter().map(|f| f.to_ascii_lowercase()).collect());
    if header.is_some() {
        lines.next();
    }
    let delimiter = lines
        .peek()
        .map_or(detect_delimiter(first), |(_, l)| detect_delimiter(l));
    let rows: Vec<Vec<Option<f64>>> = lines
        .map(|(_, line)| {
            split_fields(line, delimiter, &mut fields);
            fields.iter().map(|f| f.parse::<f64>().ok()).collect()
        })
        .collect();
    let mut counts = std::collections::BTreeMap::new();
    for row in &rows {
        *counts.entry(row.len()).or_insert(0usize) += 1;
    }
    let columns = counts
        .iter()
        .max_by_key(|(_, n)| **n)
        .map_or(0, |(c, _)| *c);
    Some(Sketch {
        delimiter,
        header,
        rows,
        columns,
    })
}

impl Sketch {
    /// Whether most sampled rows satisfy `test`.
    fn most(&self, test: impl Fn(&[Option<f64>]) -> bool) -> bool {
        let hits = self.rows.iter().filter(|r| test(r)).count();
        !self.rows.is_empty() && hits * 2 >= self.rows.len() && hits > 0
    }
}

fn unit(values: &[Option<f64>], start: usize, len: usize) -> bool {
    let Some(slice) = values.get(start..start + len) else {
        return false;
    };
    let norm2: f64 = slice.iter().map(|v| v.unwrap_or(f64::NAN).powi(2)).sum();
    (norm2 - 1.0).abs() < 0.02
}

/// Fields 1..12 of an ARKit-Data-Logger row form a rotation up to a uniform
/// scale (rows of one length, mutually orthogonal). A scaled block is still
/// that layout: the parser, not detection, says how far off it is.
fn orthonormal_rows(values: &[Option<f64>]) -> bool {
    let get = |i: usize| values.get(i).copied().flatten().unwrap_or(f64::NAN);
    let rows: Vec<[f64; 3]> = [1, 5, 9]
        .iter()
        .map(|&s| [get(s), get(s + 1), get(s + 2)])
        .collect();
    let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let scale2 = (0..3).map(|i| dot(&rows[i], &rows[i])).sum::<f64>() / 3.0;
    // A zero or non-finite block is no rotation at any scale.
    if !(scale2.is_finite() && scale2 > 1e-6) {
        return false;
    }
    (0..3).all(|i| (dot(&rows[i], &rows[i]) / scale2 - 1.0).abs() < 0.02)
        && (dot(&rows[0], &rows[1]) / scale2).abs() < 0.02
        && (dot(&rows[0], &rows[2]) / scale2).abs() < 0.02
        && (dot(&rows[1], &rows[2]) / scale2).abs() < 0.02
}

fn sniff_table(file: &InputFile, text: &str) -> Option<Candidate> {
    let s = sketch(text)?;
    let name = file.file_name().to_ascii_lowercase();
    let candidate = |format, named| Candidate {
        format,
        file: file.path.clone(),
        named,
    };
    if let Some(header) = &s.header {
        let has = |k: &str| header.iter().any(|h| h == k);
        if s.delimiter == Delimiter::Comma && ["x", "qx", "qy", "qz", "qw"].iter().all(|k| has(k)) {
            return Some(candidate(
                PoseLogFormat::StrayScanner,
                name.starts_with("odometry"),
            ));
        }
        return None;
    }
    if s.columns == 13 && s.most(orthonormal_rows) {
        return Some(candidate(
            PoseLogFormat::ArkitDataLogger,
            name.starts_with("arkit_camera_pose"),
        ));
    }
    if s.delimiter != Delimiter::Comma {
        return None;
    }
    let stray = match s.columns {
        7 => s.most(|r| unit(r, 3, 4)),
        9 | 13..=15 => s.most(|r| unit(r, 5, 4)),
        _ => false,
    };
    if stray {
        return Some(candidate(
            PoseLogFormat::StrayScanner,
            name.starts_with("odometry"),
        ));
    }
    if s.columns == 8 && s.most(|r| unit(r, 4, 4)) {
        return Some(candidate(
            PoseLogFormat::IosLogger,
            name.starts_with("arposes"),
        ));
    }
    None
}

fn sniff_json(file: &InputFile) -> Option<Candidate> {
    let bytes = &file.bytes;
    let text = match std::str::from_utf8(bytes) {
        Ok(valid) => std::borrow::Cow::Borrowed(valid),
        Err(_) => String::from_utf8_lossy(bytes),
    };
    let name = file.file_name().to_ascii_lowercase();
    let dir_candidate = |format, named| Candidate {
        format,
        file: dir_label(file.dir()),
        named,
    };
    if text.contains("\"cameraPoseARFrame\"") {
        return Some(dir_candidate(
            PoseLogFormat::ThreeDScannerApp,
            name.starts_with("frame_"),
        ));
    }
    if text.contains("\"t_00\"") && text.contains("\"t_23\"") {
        let dir = file.dir().rsplit('/').next().unwrap_or("");
        return Some(dir_candidate(
            PoseLogFormat::PolycamRaw,
            dir.ends_with("cameras"),
        ));
    }
    let candidate = |format, named| Candidate {
        format,
        file: file.path.clone(),
        named,
    };
    if text.contains("omomo-pose-log") {
        // A document whose `format` is ours; else JSON Lines when the first
        // line is such a header; else a broken native document, whose parser
        // reports where it breaks. `Probe` skips everything but `format`.
        let is_native = |p: &Probe| p.format.as_deref() == Some(super::native::FORMAT_ID);
        if let Ok(probe) = serde_json::from_slice::<Probe>(bytes) {
            return is_native(&probe).then(|| candidate(PoseLogFormat::Native, true));
        }
        let header = data_lines(&text)
            .next()
            .and_then(|(_, first)| serde_json::from_str::<Probe>(first).ok());
        return Some(match header {
            Some(h) if is_native(&h) => candidate(PoseLogFormat::NativeJsonLines, true),
            _ => candidate(PoseLogFormat::Native, true),
        });
    }
    if text.contains("\"transform_matrix\"") {
        let value: Value = serde_json::from_slice(bytes).ok()?;
        let frames = value.get("frames")?.as_array()?;
        let nerfcapture = frames.iter().any(|f| f.get("timestamp").is_some())
            || ["depth_integer_scale", "integer_depth_scale", "depth_source"]
                .iter()
                .any(|k| value.get(k).is_some());
        let format = if nerfcapture {
            PoseLogFormat::NerfCapture
        } else {
            PoseLogFormat::Nerfstudio
        };
        return Some(candidate(format, name.starts_with("transforms")));
    }
    if text.contains("\"poses\"") {
        let value: Value = serde_json::from_slice(bytes).ok()?;
        let poses = value.get("poses")?.as_array()?;
        let looks = poses
            .first()
            .is_none_or(|p| p.as_array().is_some_and(|a| a.len() == 7));
        return looks.then(|| candidate(PoseLogFormat::Record3d, name.starts_with("metadata")));
    }
    None
}

fn sniff(file: &InputFile) -> Option<Candidate> {
    let first = file.bytes.iter().find(|b| !b.is_ascii_whitespace())?;
    if *first == b'{' || *first == b'[' {
        return sniff_json(file);
    }
    // Sniff a prefix, and invalid UTF-8 leniently, so that the parser, not
    // detection, reports where the bad bytes are.
    let head = &file.bytes[..file.bytes.len().min(SNIFF_BYTES)];
    sniff_table(file, &String::from_utf8_lossy(head))
}

fn candidates(input: &InputFiles) -> Vec<Candidate> {
    let mut found: Vec<Candidate> = Vec::new();
    for file in &input.files {
        if let Some(c) = sniff(file)
            && !found.contains(&c)
        {
            found.push(c);
        }
    }
    // Polycam: the loop-closed `corrected_cameras` replace `cameras` of the
    // same capture.
    let corrected: Vec<String> = found
        .iter()
        .filter(|c| c.format == PoseLogFormat::PolycamRaw && c.file.ends_with("corrected_cameras"))
        .map(|c| c.file.trim_end_matches("corrected_cameras").to_string())
        .collect();
    found.retain(|c| {
        !(c.format == PoseLogFormat::PolycamRaw
            && !c.file.ends_with("corrected_cameras")
            && corrected.iter().any(|parent| {
                let plain = format!("{parent}cameras");
                c.file == plain || (parent.is_empty() && c.file == "cameras")
            }))
    });
    found
}

fn choose(found: Vec<Candidate>) -> Result<Candidate, PoseLogError> {
    if let [only] = found.as_slice() {
        return Ok(only.clone());
    }
    let named: Vec<&Candidate> = found.iter().filter(|c| c.named).collect();
    if let [only] = named.as_slice() {
        return Ok((*only).clone());
    }
    Err(PoseLogError::AmbiguousFormat {
        candidates: found
            .iter()
            .map(|c| format!("{}: {}", c.format.name(), c.file))
            .collect(),
    })
}

fn reject_empty(input: &InputFiles, chosen: &str) -> Result<(), PoseLogError> {
    if let Some(file) = input.get(chosen)
        && is_blank(&file.bytes)
    {
        return Err(PoseLogError::EmptyFile {
            file: file.path.clone(),
        });
    }
    Ok(())
}

/// Auto-detection (see [`super::detect_format`]).
pub(crate) fn detect(input: &InputFiles) -> Result<(PoseLogFormat, String), PoseLogError> {
    let found = candidates(input);
    if found.is_empty() {
        if let Some(file) = input.files.first()
            && input.files.iter().all(|f| is_blank(&f.bytes))
        {
            return Err(PoseLogError::EmptyFile {
                file: file.path.clone(),
            });
        }
        return Err(PoseLogError::UnknownFormat {
            files: input.paths(),
        });
    }
    let chosen = choose(found)?;
    Ok((chosen.format, chosen.file))
}

/// The file to parse when the caller names the format: the one whose
/// content fits, else the only file of the input.
pub(crate) fn file_for(input: &InputFiles, format: PoseLogFormat) -> Result<String, PoseLogError> {
    let found: Vec<Candidate> = candidates(input)
        .into_iter()
        .filter(|c| c.format == format)
        .collect();
    if !found.is_empty() {
        return Ok(choose(found)?.file);
    }
    match input.files.as_slice() {
        [only] => {
            reject_empty(input, &only.path)?;
            Ok(match format {
                PoseLogFormat::PolycamRaw | PoseLogFormat::ThreeDScannerApp => {
                    dir_label(only.dir())
                }
                _ => only.path.clone(),
            })
        }
        _ => Err(PoseLogError::FormatNotFound {
            format: format.name(),
            files: input.paths(),
        }),
    }
}
