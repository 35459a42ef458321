//! The error type of pose-log parsing: every variant names the file and,
//! where it has one, the line or field and what was expected there.

use crate::input::InputError;

/// Why a pose log could not be parsed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PoseLogError {
    /// The input could not be read (I/O, unsafe or broken archive).
    #[error(transparent)]
    Input(#[from] InputError),
    /// The file is empty (no bytes, or only whitespace and comments).
    #[error("{file} is empty")]
    EmptyFile {
        /// The file.
        file: String,
    },
    /// The text or JSON is malformed (not UTF-8, JSON syntax, a bad header).
    #[error("{file}:{line}: {message}")]
    Syntax {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// Well-formed JSON whose content does not match the format's schema
    /// (a wrong type, an unknown enum value, an unsupported version).
    #[error("{file}:{line}: {message}")]
    Schema {
        /// The file.
        file: String,
        /// 1-based line (0 when the JSON reader does not know it).
        line: usize,
        /// What is wrong, naming the field.
        message: String,
    },
    /// A required field is absent.
    #[error("{file}: missing field {field} ({expected})")]
    MissingField {
        /// The file.
        file: String,
        /// The field's path, e.g. `frames[3].transform_matrix` or `t_23`.
        field: String,
        /// What should be there.
        expected: String,
    },
    /// A row has the wrong number of fields.
    #[error("{file}:{line}: expected {expected} fields, found {found}")]
    WrongColumns {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// The accepted counts, e.g. `9 or 13-15`.
        expected: String,
        /// The count found (trailing empty fields removed).
        found: usize,
    },
    /// A numeric field holds something that is not a number.
    #[error("{file}:{line}: column {column} is not a number: {text:?}")]
    NotANumber {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// The column name (from the header or the format) or 1-based index.
        column: String,
        /// The text found.
        text: String,
    },
    /// A matrix cannot be a pose in the stated layout.
    #[error("{file}: row {line}: bad rotation: {detail}")]
    BadRotation {
        /// The file.
        file: String,
        /// 1-based line, or 0-based frame index for JSON arrays.
        line: usize,
        /// What is wrong (e.g. a 4×4 whose last row is not 0 0 0 1).
        detail: String,
    },
    /// The file holds no pose rows at all.
    #[error("{file} contains no frames")]
    NoFrames {
        /// The file.
        file: String,
    },
    /// Fewer valid frames than a track needs.
    #[error("{file} has {found} valid frame(s); a track needs at least {need}")]
    TooFewFrames {
        /// The file.
        file: String,
        /// Valid frames found.
        found: usize,
        /// Frames needed (2).
        need: usize,
    },
    /// Every row was dropped by cleaning.
    #[error("{file}: every frame is invalid: {reason}")]
    AllFramesInvalid {
        /// The file.
        file: String,
        /// The main reason.
        reason: String,
    },
    /// The time column is not a capture clock: most rows go backwards, or
    /// all rows share one timestamp.
    #[error(
        "{file}: timestamps do not increase ({backwards} of {rows} rows go back in time, \
         {duplicates} duplicate)"
    )]
    TimeNotIncreasing {
        /// The file.
        file: String,
        /// Rows read.
        rows: usize,
        /// Rows whose time is before the previous row's.
        backwards: usize,
        /// Rows whose time equals an earlier row's.
        duplicates: usize,
    },
    /// Time runs backwards more than an odd swapped row explains: two pose
    /// streams interleaved, or a second recording appended.
    #[error(
        "{file}: row {row}: time runs backwards by {first_back_s:.3} s; {count} of {steps} \
         steps go back (the largest by {largest_back_s:.3} s), so the file holds more than \
         one pose stream (interleaved clocks or an appended recording): split it into one \
         file per recording, or remove the rows of the other stream"
    )]
    TimeRunsBackwards {
        /// The file.
        file: String,
        /// The first row whose time is before the previous row's (1-based
        /// line for text formats, 0-based index for JSON arrays).
        row: usize,
        /// How far that row goes back, seconds.
        first_back_s: f64,
        /// The largest step back, seconds.
        largest_back_s: f64,
        /// Steps that go back.
        count: usize,
        /// Steps between rows.
        steps: usize,
    },
    /// Most rotations are too far from a rotation to repair (scaled or not
    /// a rotation at all).
    #[error(
        "{file}: rotation not orthonormal at row {row} ({detail}); {count} of {rows} rows are \
         like this: write pure rotations (unit quaternions, or a 3×3 block without scale)"
    )]
    NotOrthonormal {
        /// The file.
        file: String,
        /// The first such row (1-based line for text formats, 0-based index
        /// for JSON arrays and frame files).
        row: usize,
        /// How far off it is.
        detail: String,
        /// Rows with such a rotation.
        count: usize,
        /// Rows read.
        rows: usize,
    },
    /// Every pose is the identity transform, or the camera never leaves the
    /// first position with the identity rotation: ARKit's output before
    /// world tracking starts.
    #[error(
        "{file}: tracking never initialised: {identity_rows} of {rows} poses are the identity \
         transform (the camera never moves); the app recorded before ARKit found the world: \
         record again, moving the phone slowly over a textured, well-lit scene until tracking \
         starts (and with the back camera, not FaceID)"
    )]
    TrackingNeverInitialised {
        /// The file.
        file: String,
        /// Rows read.
        rows: usize,
        /// Rows at the identity (or never-moving) pose.
        identity_rows: usize,
    },
    /// Every frame is separated from its neighbours by a gap, so no stretch
    /// of the track can be interpolated.
    #[error(
        "{file}: no two of the {frames} frames are close enough in time to interpolate between \
         (the longest gap, {longest_gap_s:.1} s, ends at row {row}; at most {max_s} s between \
         poses): record continuously, or upload each recording separately",
        max_s = crate::clean::MAX_FRAME_INTERVAL_S
    )]
    NoSegment {
        /// The file.
        file: String,
        /// Frames kept.
        frames: usize,
        /// The row after the longest gap.
        row: usize,
        /// The longest gap, seconds.
        longest_gap_s: f64,
    },
    /// No file matches any known pose-log format.
    #[error("no known pose-log format in {}", files.join(", "))]
    UnknownFormat {
        /// The files looked at.
        files: Vec<String>,
    },
    /// Several files match, and file names do not settle which to use.
    #[error("several pose logs found: {}; choose a format or upload one", candidates.join(", "))]
    AmbiguousFormat {
        /// `format: file` for every candidate.
        candidates: Vec<String>,
    },
    /// A format was requested but no file in the input fits it.
    #[error("no {format} pose log among {}", files.join(", "))]
    FormatNotFound {
        /// The requested format's name.
        format: &'static str,
        /// The files looked at.
        files: Vec<String>,
    },
}

impl PoseLogError {
    /// A [`PoseLogError::Syntax`] or [`PoseLogError::Schema`] error from a
    /// serde_json failure, keeping its line.
    pub(crate) fn from_json(file: &str, err: &serde_json::Error) -> Self {
        let message = err.to_string();
        if err.is_data() {
            if let Some(field) = message
                .strip_prefix("missing field `")
                .and_then(|rest| rest.split('`').next())
            {
                return PoseLogError::MissingField {
                    file: file.to_string(),
                    field: field.to_string(),
                    expected: format!("required at line {}", err.line()),
                };
            }
            PoseLogError::Schema {
                file: file.to_string(),
                line: err.line(),
                message,
            }
        } else {
            PoseLogError::Syntax {
                file: file.to_string(),
                line: err.line(),
                message,
            }
        }
    }
}
