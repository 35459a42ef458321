//! The mesh loader's error type: one variant per way a mesh file can be
//! unusable, each naming the file and where in it the problem is.

/// Why a mesh could not be loaded. Every variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MeshError {
    /// Neither the magic bytes nor the file extension name a supported format.
    #[error("{name}: unknown mesh format (expected .obj, .ply, .glb or .gltf)")]
    UnknownFormat {
        /// The file name.
        name: String,
    },
    /// The file holds no vertices at all.
    #[error("{name}: mesh has no vertices")]
    Empty {
        /// The file name.
        name: String,
    },
    /// The file holds vertices but no triangles (a point cloud or splat).
    #[error(
        "{name}: mesh has {vertices} vertices but no faces (a point cloud or Gaussian splat is not a mesh)"
    )]
    NoFaces {
        /// The file name.
        name: String,
        /// How many vertices were read.
        vertices: usize,
    },
    /// More vertices than [`MeshOptions::max_vertices`].
    #[error("{name}: mesh has {count} vertices, more than the limit of {max}; decimate it first")]
    TooManyVertices {
        /// The file name.
        name: String,
        /// How many vertices the file declares or holds (at least).
        count: usize,
        /// The limit.
        max: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("{name}: vertex {index} has a non-finite coordinate {value:?}")]
    NonFiniteVertex {
        /// The file name.
        name: String,
        /// Index of the vertex (0-based, after merging objects).
        index: usize,
        /// The offending position.
        value: [f32; 3],
    },
    /// A face refers to a vertex that does not exist.
    #[error("{name}: {location}: vertex index {index} is out of range ({vertex_count} vertices)")]
    FaceIndexOutOfRange {
        /// The file name.
        name: String,
        /// Where: `line 14` (OBJ), `face 3` (PLY), `mesh 0 primitive 1` (glTF).
        location: String,
        /// The offending index as written (OBJ indices may be negative).
        index: i64,
        /// How many vertices were available to it.
        vertex_count: usize,
    },
    /// Every vertex is at the same point: the mesh has no size.
    #[error("{name}: mesh has zero size (all {vertices} vertices coincide)")]
    ZeroSize {
        /// The file name.
        name: String,
        /// How many vertices there are.
        vertices: usize,
    },
    /// The OBJ text could not be parsed.
    #[error("{name}: invalid obj: {reason}")]
    Obj {
        /// The file name.
        name: String,
        /// What `tobj` reported.
        reason: String,
    },
    /// The PLY header is malformed or uses an unsupported layout.
    #[error("{name}: invalid ply header, line {line}: {reason}")]
    PlyHeader {
        /// The file name.
        name: String,
        /// 1-based header line.
        line: usize,
        /// What was wrong or expected.
        reason: String,
    },
    /// The PLY body does not match its header.
    #[error("{name}: invalid ply data, {element} {index}: {reason}")]
    PlyData {
        /// The file name.
        name: String,
        /// The element being read (`vertex`, `face`, ...).
        element: String,
        /// Which instance of it (0-based).
        index: usize,
        /// What was wrong or expected.
        reason: String,
    },
    /// The GLB container (header or chunks) is malformed.
    #[error("{name}: invalid glb container: {reason}")]
    Glb {
        /// The file name.
        name: String,
        /// What was wrong or expected.
        reason: String,
    },
    /// The glTF JSON does not parse or does not follow the glTF 2.0 schema.
    #[error("{name}: invalid gltf json: {reason}")]
    GltfJson {
        /// The file name.
        name: String,
        /// The JSON error.
        reason: String,
    },
    /// A glTF reference or byte range is invalid.
    #[error("{name}: invalid gltf, {context}: {reason}")]
    Gltf {
        /// The file name.
        name: String,
        /// The object involved (`accessor 3`, `node 2`, ...).
        context: String,
        /// What was wrong or expected.
        reason: String,
    },
    /// A valid glTF feature this reader does not implement.
    #[error("{name}: unsupported gltf feature: {feature}")]
    GltfUnsupported {
        /// The file name.
        name: String,
        /// The feature (sparse accessors, external buffers, compression).
        feature: String,
    },
}
