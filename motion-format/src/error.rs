//! [`MotionError`]: the one error type of this crate, for building motions and
//! for reading and writing every file format.
//!
//! Each variant carries the context a user needs to find the problem (field,
//! frame, line, what was expected). Messages start lowercase and have no
//! trailing period.

use std::io;

/// Everything that can go wrong while building, reading or writing a motion.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MotionError {
    /// A per-frame channel does not have one entry per frame.
    #[error("{field} has {found} entries, expected {expected} (one per frame)")]
    LengthMismatch {
        /// The channel, e.g. `global_rotations` or `object.translations`.
        field: &'static str,
        /// The number of frames the motion has.
        expected: usize,
        /// The number of entries the channel has.
        found: usize,
    },
    /// The frame rate is not a positive finite number.
    #[error("frame rate {fps} is not a positive finite number")]
    InvalidFps {
        /// The rejected rate, frames per second.
        fps: f32,
    },
    /// A value is NaN or infinite.
    #[error("{field} is not finite at frame {frame}")]
    NonFinite {
        /// The channel holding the value.
        field: &'static str,
        /// The frame (or, for skeleton and mesh data, the element index).
        frame: usize,
    },
    /// A rotation is not (close to) a unit quaternion.
    #[error("{field} at frame {frame} has norm {norm}, expected a unit quaternion (within 0.1)")]
    NotUnitQuaternion {
        /// The channel holding the rotation.
        field: &'static str,
        /// The frame.
        frame: usize,
        /// The quaternion's length.
        norm: f32,
    },
    /// A body height is not a positive finite number of metres.
    #[error("body height {height_m} m is not a positive finite number")]
    InvalidHeight {
        /// The rejected height, metres.
        height_m: f32,
    },
    /// The format cannot hold a motion without frames.
    #[error("{format} export needs at least one frame")]
    EmptyMotion {
        /// The format being written.
        format: &'static str,
    },
    /// An object triangle refers to a vertex that does not exist.
    #[error("object face {face} uses vertex {index}, but the mesh has {vertex_count} vertices")]
    FaceIndexOutOfRange {
        /// The triangle index.
        face: usize,
        /// The offending vertex index.
        index: u32,
        /// The number of vertices in the mesh.
        vertex_count: usize,
    },
    /// Writing to (or reading from) the underlying stream failed.
    #[error("i/o error while {context}")]
    Io {
        /// What was being done.
        context: &'static str,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
    /// A JSON document is not valid JSON or does not match the motion schema.
    #[error("motion json line {line}, column {column}: {message}")]
    JsonSyntax {
        /// 1-based line of the problem in the input.
        line: usize,
        /// 1-based column of the problem in the input.
        column: usize,
        /// What serde_json reported.
        message: String,
    },
    /// A JSON document parsed but is not an omomo motion of a version we read.
    #[error(
        "motion json: expected format \"omomo-motion\" version 1, found format {format:?} version {version}"
    )]
    JsonUnsupported {
        /// The `format` field found.
        format: String,
        /// The `version` field found.
        version: u64,
    },
    /// A JSON field has the wrong size or an impossible value.
    #[error("motion json field {field}: expected {expected}, found {found}")]
    JsonField {
        /// Dotted path of the field, e.g. `channels.joint_positions`.
        field: String,
        /// What the schema requires.
        expected: String,
        /// What the document holds.
        found: String,
    },
    /// A BVH file is malformed.
    #[error("bvh line {line}: expected {expected}, found {found:?}")]
    BvhSyntax {
        /// 1-based line number.
        line: usize,
        /// What the grammar allows here.
        expected: String,
        /// The token found (empty at end of input).
        found: String,
    },
    /// A BVH motion row does not have one value per channel.
    #[error(
        "bvh line {line}: frame {frame} has {found} values, expected {expected} (one per channel)"
    )]
    BvhFrameLength {
        /// 1-based line number where the frame starts.
        line: usize,
        /// 0-based frame index.
        frame: usize,
        /// The number of channels in the hierarchy.
        expected: usize,
        /// The number of values found before the input ended.
        found: usize,
    },
    /// A BVH frame index is past the end of the clip.
    #[error("bvh frame {frame} out of range, the clip has {frame_count} frames")]
    BvhFrameOutOfRange {
        /// The requested frame.
        frame: usize,
        /// The number of frames in the clip.
        frame_count: usize,
    },
    /// Building the npz zip archive failed.
    #[error("npz archive entry {entry}: {source}")]
    Zip {
        /// The `.npy` entry being written.
        entry: String,
        /// The underlying zip error.
        #[source]
        source: zip::result::ZipError,
    },
    /// The GLB would exceed a size limit of the format.
    #[error("glb {what} is {size} bytes, more than the format allows ({limit})")]
    GlbTooLarge {
        /// Which part is too large (`buffer`, `file`).
        what: &'static str,
        /// Its size in bytes.
        size: u64,
        /// The limit in bytes.
        limit: u64,
    },
}

impl MotionError {
    pub(crate) fn io(context: &'static str) -> impl FnOnce(io::Error) -> MotionError {
        move |source| MotionError::Io { context, source }
    }
}
