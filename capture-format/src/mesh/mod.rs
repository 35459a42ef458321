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
//! That rotation is [`UpAxis::object_from_file`]; the capture carries it into
//! the rig offset and a native object track, so the world geometry is that of
//! the file whichever up axis is chosen (`world_vertex(t) = T_world_obj(t) · v`
//! for `v` as written in the file, after unit scaling).
//!
//! Up axis ([`MeshOptions::up_axis`], `None` = auto): glTF is +Y up by its
//! specification; OBJ and PLY have no standard, so auto reads them as +Y
//! (what ARKit, Object Capture and Polycam write) and reports that as
//! assumed; [`crate::load_capture`] then checks the assumption against the
//! object at rest and switches to +Z when the file's +z axis is the one that
//! points up. [`MeshReport`] gives the bounds, the vertex centroid and the
//! lowest point in the internal frame so callers can see where the origin
//! sits.

mod base64;
mod error;
mod gltf;
mod gltf_schema;
mod obj;
mod ply;

pub use error::MeshError;

use glam::{DQuat, Vec3};

use crate::geometry::yup_to_zup;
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
    /// +Z up already (Blender-style exports, CAD): used unchanged.
    Z,
}

impl UpAxis {
    /// The rotation `R_obj_file` taking file coordinates (after unit
    /// scaling) to the internal object frame: `v_obj = R_obj_file · v_file`.
    pub fn object_from_file(self) -> DQuat {
        match self {
            UpAxis::Y => yup_to_zup(),
            UpAxis::Z => DQuat::IDENTITY,
        }
    }

    /// `y` or `z`.
    pub fn name(self) -> &'static str {
        match self {
            UpAxis::Y => "y",
            UpAxis::Z => "z",
        }
    }

    /// Parses [`Self::name`]; `auto` (and nothing else) gives `Ok(None)`.
    pub fn from_option_name(name: &str) -> Result<Option<Self>, String> {
        match name.to_ascii_lowercase().as_str() {
            "auto" => Ok(None),
            "y" | "+y" | "y-up" | "y_up" => Ok(Some(UpAxis::Y)),
            "z" | "+z" | "z-up" | "z_up" => Ok(Some(UpAxis::Z)),
            other => Err(format!("mesh up axis `{other}`: expected auto, y or z")),
        }
    }

    /// Re-expresses internal-frame points loaded with `self` as if they had
    /// been loaded with `to` (the file's points are the same).
    pub(crate) fn reexpress(self, to: UpAxis, points: &mut [Vec3]) {
        // Exact permutations (a quaternion would round the 90° turn).
        let change: fn(Vec3) -> Vec3 = match (self, to) {
            (UpAxis::Y, UpAxis::Z) => |p| Vec3::new(p.x, p.z, -p.y),
            (UpAxis::Z, UpAxis::Y) => |p| Vec3::new(p.x, -p.z, p.y),
            _ => |p| p,
        };
        for p in points {
            *p = change(*p);
        }
    }
}

/// How a mesh's vertices were re-expressed from its file: the up axis and
/// why. [`crate::build_capture`] carries it into the offset and the track.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeshFrame {
    /// The file's up axis applied.
    pub up_axis: UpAxis,
    /// Why.
    pub source: UpAxisSource,
}

impl MeshFrame {
    /// A mesh that is already in the internal frame (built in code, not read
    /// from a file): nothing to carry, nothing to detect.
    pub const INTERNAL: Self = Self {
        up_axis: UpAxis::Z,
        source: UpAxisSource::Given,
    };
}

/// How [`MeshReport::up_axis`] was decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpAxisSource {
    /// Given in [`MeshOptions::up_axis`].
    Given,
    /// glTF, which is +Y up by its specification.
    GltfSpec,
    /// OBJ/PLY, which have no standard: +Y assumed (the ARKit apps' choice).
    Assumed,
    /// OBJ/PLY: the file axis that points up when the object rests, as seen
    /// in a gravity-aligned world (or against the camera's up estimate).
    DetectedAtRest,
}

impl UpAxisSource {
    /// A short stable name for reports.
    pub fn name(self) -> &'static str {
        match self {
            UpAxisSource::Given => "given",
            UpAxisSource::GltfSpec => "gltf_spec",
            UpAxisSource::Assumed => "assumed",
            UpAxisSource::DetectedAtRest => "detected_at_rest",
        }
    }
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
    /// Up axis of the file; `None` (the default) is auto: +Y for glTF (its
    /// specification), +Y assumed for OBJ/PLY (see the module doc).
    pub up_axis: Option<UpAxis>,
    /// Unit of the file; `None` assumes metres and detects cm/mm from an
    /// implausible size.
    pub unit: Option<MeshUnit>,
    /// Most vertices accepted (after glTF instancing), to bound memory.
    pub max_vertices: usize,
}

impl Default for MeshOptions {
    fn default() -> Self {
        Self {
            up_axis: None,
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
    /// How [`Self::up_axis`] was decided.
    pub up_axis_source: UpAxisSource,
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

    /// The frame the mesh was loaded in.
    pub fn frame(&self) -> MeshFrame {
        MeshFrame {
            up_axis: self.up_axis,
            source: self.up_axis_source,
        }
    }

    /// Switches the report to `to` for a mesh re-expressed with
    /// [`UpAxis::reexpress`]; bounds, centroid and lowest point follow.
    pub(crate) fn reexpress(&mut self, mesh: &ObjectMesh, to: MeshFrame) {
        let mut centroid = [self.centroid];
        self.up_axis.reexpress(to.up_axis, &mut centroid);
        self.centroid = centroid[0];
        let (lo, hi) = bounds(&mesh.vertices);
        self.bounds_min = lo;
        self.bounds_max = hi;
        self.lowest_point = lowest_point(&mesh.vertices);
        self.up_axis = to.up_axis;
        self.up_axis_source = to.source;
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
    let (up_axis, up_axis_source) = match (opts.up_axis, format) {
        (Some(axis), _) => (axis, UpAxisSource::Given),
        (None, MeshFormat::Glb | MeshFormat::Gltf) => (UpAxis::Y, UpAxisSource::GltfSpec),
        (None, MeshFormat::Obj | MeshFormat::Ply) => (UpAxis::Y, UpAxisSource::Assumed),
    };
    for p in &mut positions {
        let scaled = *p * scale;
        *p = match up_axis {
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
    let lowest_point = lowest_point(&positions);
    let report = MeshReport {
        source_name: name_owned(),
        format,
        vertex_count,
        face_count: faces.len(),
        degenerate_faces,
        up_axis,
        up_axis_source,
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

/// The point with the smallest z of a non-empty point set.
fn lowest_point(points: &[Vec3]) -> Vec3 {
    points
        .iter()
        .copied()
        .fold(points[0], |low, p| if p.z < low.z { p } else { low })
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
