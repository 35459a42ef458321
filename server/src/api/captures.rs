//! Wire types of `/v1/captures`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// One uploaded file as the server stored it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct UploadedFile {
    /// The file name the client sent (used to detect the format).
    pub name: String,
    /// Size in bytes.
    pub bytes: u64,
}

/// A stored capture: the uploaded files and what ingestion made of them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CaptureResponse {
    /// Capture id (`cap_` + ULID).
    pub id: String,
    /// When the capture was uploaded, RFC 3339 UTC.
    pub created_at: String,
    /// The pose log (a file or a zip export).
    pub pose_log: UploadedFile,
    /// The object mesh.
    pub mesh: UploadedFile,
    /// The rig offset file, when one was sent.
    pub offset: Option<UploadedFile>,
    /// Ingestion options as given (`options` part), or `{}`.
    #[schema(value_type = Object)]
    pub options: serde_json::Value,
    /// Object motion frames at 30 fps over all segments.
    pub frames: u64,
    /// Seconds of object motion over all segments.
    pub duration_s: f64,
    /// The full ingestion report: detected format, segments, dropped
    /// frames, warnings (schema owned by `capture-format`).
    #[schema(value_type = Object)]
    pub report: serde_json::Value,
}

/// The multipart form of `POST /v1/captures` (documentation only: the
/// server reads the parts as a stream).
#[derive(Debug, ToSchema)]
#[allow(dead_code)]
pub struct CaptureUploadForm {
    /// Pose log in any supported format (native JSON, Stray Scanner CSV,
    /// Record3D `.r3d`, Polycam, nerfstudio `transforms.json`,
    /// ARKit-Data-Logger, ios_logger, 3D Scanner App), or a zip of an export
    /// folder. The file name is used to detect the format.
    #[schema(value_type = String, format = Binary)]
    pose_log: Vec<u8>,
    /// Object mesh (OBJ, PLY, GLB); the file name selects the reader.
    #[schema(value_type = String, format = Binary)]
    mesh: Vec<u8>,
    /// Optional camera-to-object rig offset (JSON).
    #[schema(value_type = Option<String>, format = Binary)]
    offset: Option<Vec<u8>>,
    /// Optional ingestion options (JSON object).
    #[schema(value_type = Option<Object>)]
    options: Option<serde_json::Value>,
}

/// The `options` part of a capture upload: how to read the files. Every
/// field is optional; by default the format is detected, up and floor come
/// from the pose log, and the mesh's up axis and unit are detected.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CaptureOptionsBody {
    /// Force a pose-log format by its kebab-case name (as in the report's
    /// `format`), instead of detecting it.
    pub format: Option<String>,
    /// Up direction in the pose log's world, `[x, y, z]`.
    pub up: Option<[f64; 3]>,
    /// Floor height along up in the pose log's world, metres.
    pub floor_height: Option<f64>,
    /// Up axis of the mesh file (`auto` when absent). It never moves the
    /// object in the world, which is `T_world_obj(t) · v` for `v` as written
    /// in the file; it picks the object's own up, which gravity is taken from
    /// in worlds without it (Record3D).
    #[serde(alias = "mesh_up")]
    pub mesh_up_axis: Option<MeshUpAxis>,
    /// Length unit of the mesh file (detected from its size when absent).
    pub mesh_unit: Option<MeshUnitName>,
    /// Camera axes of the pose log's rotations, instead of what its format
    /// documents or its data show (an old 7-column Stray log).
    pub camera_axes: Option<CameraAxesName>,
}

/// A camera-axis convention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum CameraAxesName {
    /// ARKit / OpenGL: x right, y up, looking down -z.
    Gl,
    /// OpenCV: x right, y down, looking down +z.
    Cv,
}

/// Up axis of a mesh file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum MeshUpAxis {
    /// glTF: +Y (its specification); OBJ/PLY: the file axis that points up
    /// while the object rests, +Y when nothing tells.
    Auto,
    /// +Y up (ARKit, Object Capture, glTF).
    Y,
    /// +Z up (Blender-style exports).
    Z,
}

/// Length unit of a mesh file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub enum MeshUnitName {
    /// Metres.
    #[serde(rename = "m")]
    Metre,
    /// Centimetres.
    #[serde(rename = "cm")]
    Centimetre,
    /// Millimetres.
    #[serde(rename = "mm")]
    Millimetre,
}
