//! Object meshes in: OBJ, PLY (ASCII and binary) and glTF 2.0 (`.glb`, or
//! `.gltf` with embedded base64 buffers) into one [`ObjectMesh`].
//!
//! This module owns everything between "the user uploaded a mesh file" and
//! "a validated triangle mesh in metres, internal z-up frame": format
//! detection, triangulation, scene-graph flattening (glTF), validation, unit
//! detection and the y-up → z-up boundary conversion. Each format reader lives
//! in its own file and only produces a raw triangle soup in the file's own
//! axes and units; the checks and conversions shared by every format are here,
//! so every format fails in the same specific ways ([`MeshError`]).
//!
//! Object frame: the mesh keeps **the file's origin** — we do not recentre,
//! because a rig offset (`T_obj_cam`) measured by the user refers to the mesh
//! as they exported it. Only the axes are changed (y-up files are rotated to
//! z up, `(x, y, z)_zup = (x, -z, y)_yup`) and the unit is scaled to metres.
//! [`MeshReport`] gives the bounds, the vertex centroid and the lowest point
//! in that frame so callers can see where the origin sits.

mod base64;
mod error;
mod gltf;
mod gltf_schema;
mod obj;
mod ply;

pub use error::MeshError;

use glam::Vec3;

use crate::object::ObjectMesh;

/// Smallest plausible object extent (largest side of the bounding box), metres.
const MIN_PLAUSIBLE_EXTENT_M: f32 = 0.05;
/// Largest plausible object extent, metres: OMOMO's objects (tables, boxes,
/// chairs, lamps) are all under 2 m; 3 m leaves room for long poles.
const MAX_PLAUSIBLE_EXTENT_M: f32 = 3.0;

/// Which file axis points up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UpAxis {
    /// +Y up: ARKit-derived OBJ/PLY files and glTF (by its spec). Converted
    /// to the internal frame with `(x, y, z)_zup = (x, -z, y)_yup`.
    #[default]
    Y,
    /// +Z up already (Blender-style exports): used unchanged.
    Z,
}

/// A length unit a mesh file may be written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshUnit {
    /// Metres (ARKit, Object Capture, Polycam, glTF).
    Metre,
    /// Centimetres.
    Centimetre,
    /// Millimetres (CAD exports).
    Millimetre,
}

impl MeshUnit {
    /// How many metres one file unit is.
    pub fn metres_per_unit(self) -> f32 {
        match self {
            MeshUnit::Metre => 1.0,
            MeshUnit::Centimetre => 0.01,
            MeshUnit::Millimetre => 0.001,
        }
    }

    /// The unit's symbol: `m`, `cm` or `mm`.
    pub fn symbol(self) -> &'static str {
        match self {
            MeshUnit::Metre => "m",
            MeshUnit::Centimetre => "cm",
            MeshUnit::Millimetre => "mm",
        }
    }
}

/// How the unit in [`MeshReport::unit`] was decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnitSource {
    /// Given in [`MeshOptions::unit`].
    Given,
    /// Metres assumed; the size was plausible (or nothing better fitted).
    Assumed,
    /// Detected from an implausible size in metres; see the report warnings.
    Detected,
}

/// The mesh file formats [`load_mesh`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFormat {
    /// Wavefront OBJ (via `tobj`; polygons triangulated, all objects merged).
    Obj,
    /// Stanford PLY, ASCII or binary.
    Ply,
    /// Binary glTF 2.0.
    Glb,
    /// glTF 2.0 JSON with embedded (data URI) buffers.
    Gltf,
}

impl MeshFormat {
    /// Lowercase name, as in file extensions.
    pub fn name(self) -> &'static str {
        match self {
            MeshFormat::Obj => "obj",
            MeshFormat::Ply => "ply",
            MeshFormat::Glb => "glb",
            MeshFormat::Gltf => "gltf",
        }
    }
}

/// Options for [`load_mesh`].
#[derive(Debug, Clone, PartialEq)]
pub struct MeshOptions {
    /// Up axis of the file (default +Y).
    pub up_axis: UpAxis,
    /// Unit of the file; `None` assumes metres and detects cm/mm from an
    /// implausible size.
    pub unit: Option<MeshUnit>,
    /// Most vertices accepted (after glTF instancing), to bound memory.
    pub max_vertices: usize,
}

impl Default for MeshOptions {
    fn default() -> Self {
        Self {
            up_axis: UpAxis::Y,
            unit: None,
            max_vertices: 5_000_000,
        }
    }
}

/// What [`load_mesh`] found and decided. All positions are in the internal
/// object frame (metres, z up, the file's origin).
#[derive(Debug, Clone, PartialEq)]
pub struct MeshReport {
    /// The file name the mesh was loaded from.
    pub source_name: String,
    /// The format that was read.
    pub format: MeshFormat,
    /// Number of vertices.
    pub vertex_count: usize,
    /// Number of triangles.
    pub face_count: usize,
    /// Triangles with a repeated vertex index (kept, but they have no area).
    pub degenerate_faces: usize,
    /// The file's up axis that was applied.
    pub up_axis: UpAxis,
    /// The file's unit that was applied.
    pub unit: MeshUnit,
    /// How [`Self::unit`] was decided.
    pub unit_source: UnitSource,
    /// Bounding-box minimum, metres.
    pub bounds_min: Vec3,
    /// Bounding-box maximum, metres.
    pub bounds_max: Vec3,
    /// Mean of the vertex positions, metres.
    pub centroid: Vec3,
    /// The vertex with the smallest z, metres.
    pub lowest_point: Vec3,
    /// Things the user should know (unit rescaling, skipped primitives).
    pub warnings: Vec<String>,
}

impl MeshReport {
    /// Bounding-box size per axis, metres.
    pub fn extent_m(&self) -> Vec3 {
        self.bounds_max - self.bounds_min
    }
}

/// A triangle soup in the file's own axes and units, as a format reader
/// produced it; validated and converted by [`finish`].
#[derive(Debug, Default)]
struct RawMesh {
    positions: Vec<Vec3>,
    faces: Vec<[u32; 3]>,
    warnings: Vec<String>,
}

/// Picks the format from the magic bytes first (definitive), then the
/// extension, then "looks like JSON" for glTF.
fn detect_format(name: &str, bytes: &[u8]) -> Option<MeshFormat> {
    if bytes.starts_with(b"glTF") {
        return Some(MeshFormat::Glb);
    }
    if bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n") {
        return Some(MeshFormat::Ply);
    }
    let lower = name.to_ascii_lowercase();
    let by_extension = [
        (".obj", MeshFormat::Obj),
        (".ply", MeshFormat::Ply),
        (".glb", MeshFormat::Glb),
        (".gltf", MeshFormat::Gltf),
    ];
    if let Some((_, format)) = by_extension.iter().find(|(ext, _)| lower.ends_with(ext)) {
        return Some(*format);
    }
    let first = bytes.iter().find(|b| !b.is_ascii_whitespace());
    (first == Some(&b'{')).then_some(MeshFormat::Gltf)
}

/// Loads a mesh file into the internal object frame (metres, z up, the file's
/// origin) and reports what was found.
///
/// `name` is the file name (its extension selects the format when the magic
/// bytes do not). Fails with a specific [`MeshError`] on empty, non-finite,
/// oversized, face-less or out-of-range input; never panics.
///
/// ```
/// use capture_format::mesh::{load_mesh, MeshOptions};
///
/// let obj = b"v 0 0 0\nv 0.5 0 0\nv 0 0.5 0\nv 0 0 0.5\nf 1 2 3\nf 1 2 4\n";
/// let (mesh, report) = load_mesh("box.obj", obj, &MeshOptions::default()).unwrap();
/// assert_eq!(mesh.faces.len(), 2);
/// // File +Y (vertex 3) becomes internal +Z.
/// assert_eq!(mesh.vertices[2].z, 0.5);
/// assert_eq!(report.face_count, 2);
/// ```
pub fn load_mesh(
    name: &str,
    bytes: &[u8],
    opts: &MeshOptions,
) -> Result<(ObjectMesh, MeshReport), MeshError> {
    let format = detect_format(name, bytes).ok_or_else(|| MeshError::UnknownFormat {
        name: name.to_string(),
    })?;
    // Faces store u32 indices, so no limit can exceed what they address.
    let max_vertices = opts.max_vertices.min(u32::MAX as usize);
    let raw = match format {
        MeshFormat::Obj => obj::parse(name, bytes, max_vertices)?,
        MeshFormat::Ply => ply::parse(name, bytes, max_vertices)?,
        MeshFormat::Glb => gltf::parse_glb(name, bytes, max_vertices)?,
        MeshFormat::Gltf => gltf::parse_gltf(name, bytes, max_vertices)?,
    };
    finish(name, format, raw, opts)
}

/// The checks and conversions every format shares.
fn finish(
    name: &str,
    format: MeshFormat,
    raw: RawMesh,
    opts: &MeshOptions,
) -> Result<(ObjectMesh, MeshReport), MeshError> {
    let RawMesh {
        mut positions,
        faces,
        mut warnings,
    } = raw;
    let name_owned = || name.to_string();
    if positions.is_empty() {
        return Err(MeshError::Empty { name: name_owned() });
    }
    if positions.len() > opts.max_vertices {
        return Err(MeshError::TooManyVertices {
            name: name_owned(),
            count: positions.len(),
            max: opts.max_vertices,
        });
    }
    if let Some((index, p)) = positions.iter().enumerate().find(|(_, p)| !p.is_finite()) {
        return Err(MeshError::NonFiniteVertex {
            name: name_owned(),
            index,
            value: p.to_array(),
        });
    }
    if faces.is_empty() {
        return Err(MeshError::NoFaces {
            name: name_owned(),
            vertices: positions.len(),
        });
    }
    let vertex_count = positions.len();
    for (face_index, face) in faces.iter().enumerate() {
        if let Some(&bad) = face.iter().find(|&&i| i as usize >= vertex_count) {
            return Err(MeshError::FaceIndexOutOfRange {
                name: name_owned(),
                location: format!("triangle {face_index}"),
                index: i64::from(bad),
                vertex_count,
            });
        }
    }
    let (lo, hi) = bounds(&positions);
    let extent = (hi - lo).max_element();
    if extent == 0.0 {
        return Err(MeshError::ZeroSize {
            name: name_owned(),
            vertices: vertex_count,
        });
    }

    let (unit, unit_source) = match opts.unit {
        Some(unit) => (unit, UnitSource::Given),
        None => detect_unit(extent, &mut warnings),
    };
    let scale = unit.metres_per_unit();
    let extent_m = extent * scale;
    if unit_source != UnitSource::Detected
        && !(MIN_PLAUSIBLE_EXTENT_M..=MAX_PLAUSIBLE_EXTENT_M).contains(&extent_m)
    {
        warnings.push(format!(
            "mesh is {extent_m:.3} m across, outside the plausible {MIN_PLAUSIBLE_EXTENT_M}-{MAX_PLAUSIBLE_EXTENT_M} m for a hand-held object; check its unit ({})",
            unit.symbol()
        ));
    }
    for p in &mut positions {
        let scaled = *p * scale;
        *p = match opts.up_axis {
            UpAxis::Y => Vec3::new(scaled.x, -scaled.z, scaled.y),
            UpAxis::Z => scaled,
        };
    }

    let degenerate_faces = faces
        .iter()
        .filter(|[a, b, c]| a == b || b == c || a == c)
        .count();
    if degenerate_faces > 0 {
        warnings.push(format!(
            "{degenerate_faces} of {} triangles repeat a vertex (zero area)",
            faces.len()
        ));
    }
    let (bounds_min, bounds_max) = bounds(&positions);
    let sum = positions
        .iter()
        .fold(glam::DVec3::ZERO, |acc, p| acc + p.as_dvec3());
    let centroid = (sum / positions.len() as f64).as_vec3();
    let lowest_point = positions
        .iter()
        .copied()
        .fold(positions[0], |low, p| if p.z < low.z { p } else { low });
    let report = MeshReport {
        source_name: name_owned(),
        format,
        vertex_count,
        face_count: faces.len(),
        degenerate_faces,
        up_axis: opts.up_axis,
        unit,
        unit_source,
        bounds_min,
        bounds_max,
        centroid,
        lowest_point,
        warnings,
    };
    Ok((
        ObjectMesh {
            vertices: positions,
            faces,
        },
        report,
    ))
}

/// Axis-aligned bounds of a non-empty point set.
fn bounds(points: &[Vec3]) -> (Vec3, Vec3) {
    points.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}

/// Assumes metres; if the extent is implausible in metres but plausible in
/// centimetres or millimetres, picks that unit and says so. Extents of
/// 50-300 units fit both cm and mm: centimetres win there (a 0.5-3 m object
/// is likelier than a 5-30 cm one for whole-body manipulation).
fn detect_unit(extent: f32, warnings: &mut Vec<String>) -> (MeshUnit, UnitSource) {
    let plausible = |unit: MeshUnit| {
        (MIN_PLAUSIBLE_EXTENT_M..=MAX_PLAUSIBLE_EXTENT_M)
            .contains(&(extent * unit.metres_per_unit()))
    };
    if plausible(MeshUnit::Metre) || extent < MIN_PLAUSIBLE_EXTENT_M {
        return (MeshUnit::Metre, UnitSource::Assumed);
    }
    for unit in [MeshUnit::Centimetre, MeshUnit::Millimetre] {
        if plausible(unit) {
            warnings.push(format!(
                "mesh would be {extent:.3} m across in metres, so it was read as {}: {:.3} m (pass the unit explicitly if this is wrong)",
                unit.symbol(),
                extent * unit.metres_per_unit()
            ));
            return (unit, UnitSource::Detected);
        }
    }
    (MeshUnit::Metre, UnitSource::Assumed)
}
