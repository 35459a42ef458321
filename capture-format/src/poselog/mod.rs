//! Pose-log parsers: every supported iPhone export format in, one
//! [`CameraTrack`] out (camera-to-world, GL camera axes, seconds from the
//! first frame), with a report of what was detected, converted and dropped.
//!
//! One file per format decodes its layout into raw samples and states its
//! conventions ([`crate::clean`] then applies the same cleaning rules to all
//! of them). The conventions are those of `shared/spec/arkit.md`:
//!
//! | format | file(s) | rotation | camera axes | world | time |
//! |---|---|---|---|---|---|
//! | [`Native`](PoseLogFormat::Native) | `*.json` / `*.jsonl` (below) | 4×4 row-major or xyzw | `gl` or `cv` (key) | `arkit` or `zup` (key) | `time_unit` key |
//! | Stray Scanner | `odometry.csv` (7, 9 or 13–15 columns) | qx,qy,qz,qw | **CV** | ARKit | s |
//! | Record3D | `.r3d` → `metadata`, `metadata.json` | qx,qy,qz,qw | GL | first camera | `frameTimestamps` or index / `fps` |
//! | Polycam raw | `(corrected_)cameras/<µs>.json` | `t_00..t_23` row-major 3×4 | GL | ARKit | µs |
//! | nerfstudio | `transforms.json` | nested rows 4×4 | GL | z up | none: `fps` key or 30 Hz |
//! | NeRFCapture | `transforms.json` with per-frame `timestamp` | nested rows 4×4 | GL | ARKit | s |
//! | ARKit-Data-Logger | `ARKit_camera_pose.txt` | 3×4 row-major | GL | ARKit | ns |
//! | ios_logger | `ARposes.txt` (+ `Frames.txt` intrinsics) | qw,qx,qy,qz | GL | ARKit | UNIX s |
//! | 3D Scanner App | `frame_*.json` | `cameraPoseARFrame` 4×4 row-major | GL | ARKit | s |
//!
//! Detection ([`detect_format`]) looks at content (JSON keys, headers,
//! column counts, unit quaternions / orthonormal rows in the first rows);
//! canonical file names only break ties.
//!
//! # The native format (version 1)
//!
//! Our own format, for tools that write poses directly (for example an
//! object track exported from Blender). Schema:
//! `capture-format/schemas/native-pose-log.schema.json`.
//!
//! ```json
//! {"format": "omomo-pose-log", "version": 1, "kind": "camera",
//!  "time_unit": "s", "camera_axes": "gl", "world": "arkit",
//!  "frames": [
//!    {"timestamp": 0.0, "transform": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1],
//!     "intrinsics": {"fx": 1450, "fy": 1450, "cx": 960, "cy": 720, "width": 1920, "height": 1440},
//!     "tracking_state": "normal"},
//!    {"timestamp": 0.0167, "position": [0, 0, 0.01], "orientation": [0, 0, 0, 1]}],
//!  "floor_planes": [{"height": -1.4}]}
//! ```
//!
//! `format`, `version`, `kind` and `frames` are required, and every frame
//! needs `timestamp` and either `transform` (16 numbers, row-major, last row
//! 0 0 0 1) or `position` + `orientation` (quaternion x, y, z, w).
//! `time_unit` is `s`, `ms`, `us` or `ns` (inferred from the intervals, with
//! a warning, when absent); `camera_axes` defaults to `gl`; `world` defaults
//! to `arkit` (+y up; `zup` is +z up) and `floor_planes[].height` is along
//! that up axis. `kind: "object"` means the poses are object-to-world and
//! are returned unchanged in [`ParsedPoseLog::track`] (no camera-axis
//! conversion; `camera_axes` must then be absent or `gl`). The JSON Lines
//! variant puts everything but `frames` in a header object on the first
//! line, then one frame object per line.

mod arkit_data_logger;
mod detect;
mod error;
mod ios_logger;
mod layout;
pub mod native;
mod nerf;
mod polycam;
mod record3d;
mod scanner3d;
mod stray;
mod text;

use std::ops::Range;

use glam::DVec3;

use crate::clean::{Cleaned, mean_down_in_camera};
pub use crate::clean::{DropReason, DroppedFrames, Gap, TimeUnit};
use crate::input::InputFiles;
use crate::track::{CameraTrack, SourceWorld};
pub use error::PoseLogError;

/// A supported pose-log format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum PoseLogFormat {
    /// Our versioned JSON document.
    Native,
    /// Our versioned JSON Lines stream (header line, then one frame a line).
    NativeJsonLines,
    /// Stray Scanner `odometry.csv`.
    StrayScanner,
    /// Record3D `.r3d` (`metadata`) or `metadata.json`.
    Record3d,
    /// Polycam raw export camera JSONs.
    PolycamRaw,
    /// nerfstudio `transforms.json`.
    Nerfstudio,
    /// NeRFCapture offline `transforms.json`.
    NerfCapture,
    /// ARKit-Data-Logger `ARKit_camera_pose.txt`.
    ArkitDataLogger,
    /// ios_logger `ARposes.txt` (+ `Frames.txt`).
    IosLogger,
    /// 3D Scanner App "All Data" `frame_*.json`.
    ThreeDScannerApp,
}

impl PoseLogFormat {
    /// Every format.
    pub const ALL: [PoseLogFormat; 10] = [
        PoseLogFormat::Native,
        PoseLogFormat::NativeJsonLines,
        PoseLogFormat::StrayScanner,
        PoseLogFormat::Record3d,
        PoseLogFormat::PolycamRaw,
        PoseLogFormat::Nerfstudio,
        PoseLogFormat::NerfCapture,
        PoseLogFormat::ArkitDataLogger,
        PoseLogFormat::IosLogger,
        PoseLogFormat::ThreeDScannerApp,
    ];

    /// The stable, kebab-case name (API parameters, reports).
    pub fn name(&self) -> &'static str {
        match self {
            PoseLogFormat::Native => "native",
            PoseLogFormat::NativeJsonLines => "native-jsonl",
            PoseLogFormat::StrayScanner => "stray-scanner",
            PoseLogFormat::Record3d => "record3d",
            PoseLogFormat::PolycamRaw => "polycam-raw",
            PoseLogFormat::Nerfstudio => "nerfstudio",
            PoseLogFormat::NerfCapture => "nerfcapture",
            PoseLogFormat::ArkitDataLogger => "arkit-data-logger",
            PoseLogFormat::IosLogger => "ios-logger",
            PoseLogFormat::ThreeDScannerApp => "3d-scanner-app",
        }
    }

    /// The format with this [`name`](Self::name) (case and `_`/`-` ignored).
    pub fn from_name(name: &str) -> Option<Self> {
        let wanted = name.trim().to_ascii_lowercase().replace('_', "-");
        Self::ALL.into_iter().find(|f| f.name() == wanted)
    }
}

/// What the poses of a log describe.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseKind {
    /// Camera-to-world poses of the phone.
    Camera,
    /// Object-to-world poses, given directly (native format only).
    Object,
}

/// A camera-axis convention.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraAxes {
    /// x right, y up, looking down −z (ARKit, OpenGL).
    Gl,
    /// x right, y down, looking down +z (OpenCV).
    Cv,
}

impl CameraAxes {
    /// Parses `gl` or `cv` (any case), as command lines and the API write it.
    pub fn from_name(name: &str) -> Result<Self, String> {
        match name.trim().to_ascii_lowercase().as_str() {
            "gl" => Ok(CameraAxes::Gl),
            "cv" => Ok(CameraAxes::Cv),
            _ => Err(format!("unknown camera axes `{name}`: use `gl` or `cv`")),
        }
    }
}

/// Choices a caller can make instead of detection.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ParseOptions {
    /// Parse as this format instead of detecting one.
    pub format: Option<PoseLogFormat>,
    /// Override the camera-axis convention the format documents (for
    /// example a Stray log whose quaternions turn out to be unflipped GL
    /// rotations; see the warning [`parse_pose_log`] gives for it).
    pub camera_axes: Option<CameraAxes>,
}

/// A parsed, cleaned pose log.
#[derive(Debug, Clone)]
pub struct ParsedPoseLog {
    /// The format that was parsed.
    pub format: PoseLogFormat,
    /// Camera or object poses.
    pub kind: PoseKind,
    /// The poses: camera-to-world in GL camera axes for [`PoseKind::Camera`];
    /// for [`PoseKind::Object`] the frames hold object-to-world poses.
    pub track: CameraTrack,
    /// The file (or folder, for per-frame formats) the poses came from.
    pub source_file: String,
    /// The source conventions, human readable.
    pub conventions: String,
    /// The unit the source's timestamps were in.
    pub time_unit: TimeUnit,
    /// Pose rows (or frame objects / files) read.
    pub rows_read: usize,
    /// Frames in [`ParsedPoseLog::track`].
    pub frames_kept: usize,
    /// Rows not kept, by reason.
    pub dropped: Vec<DroppedFrames>,
    /// Time spans of tracking loss `(first lost row, last lost row)`,
    /// seconds from the first kept frame (negative before it).
    pub tracking_loss: Vec<(f64, f64)>,
    /// Frame index ranges between gaps (never interpolate across them).
    pub segments: Vec<Range<usize>>,
    /// Intervals longer than 1.5 × the median interval, or than
    /// [`MAX_FRAME_INTERVAL_S`](crate::clean::MAX_FRAME_INTERVAL_S).
    pub gaps: Vec<Gap>,
    /// 1 / median frame interval, Hz.
    pub native_rate_hz: f64,
    /// Floor heights along the world up axis, from floor-plane anchors.
    pub floor_heights: Vec<f64>,
    /// World up, when the format states one.
    pub up_hint: Option<DVec3>,
    /// Everything that was assumed, repaired or looks suspicious.
    pub warnings: Vec<String>,
}

/// Detects the format (see [`detect_format`]) and parses the log.
pub fn parse_pose_log(
    input: &InputFiles,
    format: Option<PoseLogFormat>,
) -> Result<ParsedPoseLog, PoseLogError> {
    parse_pose_log_with(
        input,
        &ParseOptions {
            format,
            camera_axes: None,
        },
    )
}

/// [`parse_pose_log`] with [`ParseOptions`].
pub fn parse_pose_log_with(
    input: &InputFiles,
    options: &ParseOptions,
) -> Result<ParsedPoseLog, PoseLogError> {
    let (format, file) = match options.format {
        Some(format) => (format, detect::file_for(input, format)?),
        None => detect_format(input)?,
    };
    match format {
        PoseLogFormat::Native | PoseLogFormat::NativeJsonLines => {
            native::parse(input, &file, format, options)
        }
        PoseLogFormat::StrayScanner => stray::parse(input, &file, options),
        PoseLogFormat::Record3d => record3d::parse(input, &file, options),
        PoseLogFormat::PolycamRaw => polycam::parse(input, &file, options),
        PoseLogFormat::Nerfstudio | PoseLogFormat::NerfCapture => {
            nerf::parse(input, &file, format, options)
        }
        PoseLogFormat::ArkitDataLogger => arkit_data_logger::parse(input, &file, options),
        PoseLogFormat::IosLogger => ios_logger::parse(input, &file, options),
        PoseLogFormat::ThreeDScannerApp => scanner3d::parse(input, &file, options),
    }
}

/// Finds the pose log in an input by content (JSON keys, headers, column
/// counts and what the first rows hold); file names only break ties.
/// Returns the format and the file (or folder) to parse.
pub fn detect_format(input: &InputFiles) -> Result<(PoseLogFormat, String), PoseLogError> {
    detect::detect(input)
}

/// The format-specific facts that go into a [`ParsedPoseLog`] beside the
/// cleaned track.
pub(crate) struct Source {
    pub format: PoseLogFormat,
    pub kind: PoseKind,
    pub file: String,
    pub conventions: String,
    pub floor_heights: Vec<f64>,
    pub up_hint: Option<DVec3>,
    pub warnings: Vec<String>,
}

impl Source {
    /// A camera log in its format's stated conventions.
    pub fn camera(format: PoseLogFormat, file: &str, conventions: String) -> Self {
        Self {
            format,
            kind: PoseKind::Camera,
            file: file.to_string(),
            conventions,
            floor_heights: Vec::new(),
            up_hint: None,
            warnings: Vec::new(),
        }
    }

    /// Puts the cleaned track and the source facts together, adding the
    /// hold-orientation check for camera tracks in a y-up world.
    pub fn finish(self, cleaned: Cleaned) -> ParsedPoseLog {
        let mut warnings = self.warnings;
        warnings.extend(cleaned.warnings);
        let up_hint = self.up_hint.or(match cleaned.track.world {
            SourceWorld::ArkitGravity => Some(DVec3::Y),
            SourceWorld::ZUp => Some(DVec3::Z),
            SourceWorld::FirstCamera => None,
        });
        if self.kind == PoseKind::Camera && cleaned.track.world == SourceWorld::ArkitGravity {
            let down = mean_down_in_camera(&cleaned.track.frames);
            if down.y > 0.5 {
                warnings.push(format!(
                    "the camera image-down axis points to world up (mean world-down in GL \
                     camera axes is {:.2}, {:.2}, {:.2}): either the phone was held in \
                     landscape with the front camera on the right, or the rotations use the other \
                     camera-axis convention than {} documents; kept the documented convention \
                     (set camera_axes to override)",
                    down.x,
                    down.y,
                    down.z,
                    self.format.name()
                ));
            }
        }
        ParsedPoseLog {
            format: self.format,
            kind: self.kind,
            frames_kept: cleaned.track.frames.len(),
            track: cleaned.track,
            source_file: self.file,
            conventions: self.conventions,
            time_unit: cleaned.time_unit,
            rows_read: cleaned.rows_read,
            dropped: cleaned.dropped,
            tracking_loss: cleaned.tracking_loss,
            segments: cleaned.segments,
            gaps: cleaned.gaps,
            native_rate_hz: cleaned.native_rate_hz,
            floor_heights: self.floor_heights,
            up_hint,
            warnings,
        }
    }
}

/// The camera-axes flag for cleaning: the caller's override, else the
/// format's documented convention.
pub(crate) fn axes_are_cv(options: &ParseOptions, documented: CameraAxes) -> bool {
    options.camera_axes.unwrap_or(documented) == CameraAxes::Cv
}

/// Fetches a file the detector named.
pub(crate) fn file<'a>(input: &'a InputFiles, path: &str) -> Result<&'a [u8], PoseLogError> {
    input
        .get(path)
        .map(|f| f.bytes.as_slice())
        .ok_or_else(|| PoseLogError::UnknownFormat {
            files: input.paths(),
        })
}
