//! glTF 2.0 meshes, binary (`.glb`) or JSON (`.gltf`) with embedded base64
//! buffers, read by a minimal hand-written reader (serde_json for the JSON):
//! the `gltf` crate would add an image stack and more for a few hundred lines
//! of geometry.
//!
//! The default scene (or the first scene, or every root node when there are
//! no scenes) is walked and node transforms (TRS or matrix) are flattened into
//! the vertex positions, so the mesh is what a viewer shows. Every primitive
//! with mode TRIANGLES, TRIANGLE_STRIP or TRIANGLE_FAN contributes, indexed or
//! not; point and line primitives are skipped with a warning. Sparse
//! accessors, external buffers, quantised positions and required geometry
//! extensions (compression, instancing, anything unknown) are rejected with
//! [`MeshError::GltfUnsupported`]; required material and texture extensions
//! are ignored with a warning.

use glam::{DMat4, DQuat, DVec3};

use super::base64::decode_base64;
use super::gltf_schema::{Accessor, Buffer, Node, Primitive, Root};
use super::{MeshError, RawMesh};

const GLB_MAGIC: &[u8; 4] = b"glTF";
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;
const COMPONENT_F32: u32 = 5126;
/// Prefixes of required extensions that only affect appearance, so a
/// geometry reader may ignore them.
const NON_GEOMETRY_EXTENSIONS: [&str; 4] = [
    "KHR_materials_",
    "KHR_texture_",
    "EXT_texture_",
    "KHR_lights_punctual",
];
pub(super) const MODE_TRIANGLES: u32 = 4;
const MODE_TRIANGLE_STRIP: u32 = 5;
const MODE_TRIANGLE_FAN: u32 = 6;

/// Parses a `.glb` file.
pub(super) fn parse_glb(
    name: &str,
    bytes: &[u8],
    max_vertices: usize,
) -> Result<RawMesh, MeshError> {
    let glb_error = |reason: String| MeshError::Glb {
        name: name.to_string(),
        reason,
    };
    let word = |at: usize| -> Result<u32, MeshError> {
        let chunk = bytes
            .get(at..at + 4)
            .ok_or_else(|| glb_error(format!("truncated at byte {at}")))?;
        Ok(u32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]))
    };
    if bytes.get(..4) != Some(GLB_MAGIC.as_slice()) {
        return Err(glb_error("missing `glTF` magic".to_string()));
    }
    let version = word(4)?;
    if version != 2 {
        return Err(glb_error(format!("version {version}, expected 2")));
    }
    let total = word(8)? as usize;
    if total > bytes.len() {
        return Err(glb_error(format!(
            "header says {total} bytes, file has {}",
            bytes.len()
        )));
    }
    let mut chunks = Vec::new();
    let mut at = 12;
    while at + 8 <= total {
        let length = word(at)? as usize;
        let kind = word(at + 4)?;
        let start = at + 8;
        let data = bytes
            .get(start..start.saturating_add(length))
            .filter(|_| start + length <= total)
            .ok_or_else(|| glb_error(format!("chunk at byte {at} runs past the end")))?;
        chunks.push((kind, data));
        at = start + length;
    }
    let Some(&(CHUNK_JSON, json)) = chunks.first() else {
        return Err(glb_error("first chunk is not JSON".to_string()));
    };
    let bin = chunks
        .iter()
        .skip(1)
        .find(|(kind, _)| *kind == CHUNK_BIN)
        .map(|(_, data)| *data);
    parse_document(name, json, bin, max_vertices)
}

/// Parses a `.gltf` JSON file with embedded buffers.
pub(super) fn parse_gltf(
    name: &str,
    bytes: &[u8],
    max_vertices: usize,
) -> Result<RawMesh, MeshError> {
    parse_document(name, bytes, None, max_vertices)
}

fn gltf_error(name: &str, context: String, reason: impl Into<String>) -> MeshError {
    MeshError::Gltf {
        name: name.to_string(),
        context,
        reason: reason.into(),
    }
}

fn unsupported(name: &str, feature: String) -> MeshError {
    MeshError::GltfUnsupported {
        name: name.to_string(),
        feature,
    }
}

fn parse_document(
    name: &str,
    json: &[u8],
    bin: Option<&[u8]>,
    max_vertices: usize,
) -> Result<RawMesh, MeshError> {
    let root: Root = serde_json::from_slice(json).map_err(|e| MeshError::GltfJson {
        name: name.to_string(),
        reason: e.to_string(),
    })?;
    let mut warnings = Vec::new();
    for extension in &root.extensions_required {
        if NON_GEOMETRY_EXTENSIONS
            .iter()
            .any(|prefix| extension.starts_with(prefix))
        {
            warnings.push(format!(
                "ignored required gltf extension {extension} (it does not change geometry)"
            ));
        } else {
            // Compression, quantisation, instancing or unknown: the positions
            // cannot be read correctly without it.
            return Err(unsupported(name, format!("required extension {extension}")));
        }
    }
    let buffers = root
        .buffers
        .iter()
        .enumerate()
        .map(|(i, buffer)| load_buffer(name, i, buffer, bin))
        .collect::<Result<Vec<_>, _>>()?;
    let reader = Reader {
        name,
        root: &root,
        buffers,
    };
    let mut raw = RawMesh {
        warnings,
        ..RawMesh::default()
    };
    let mut skipped = 0usize;
    for (mesh_index, transform) in mesh_instances(name, &root, &mut raw.warnings)? {
        let mesh = root
            .meshes
            .get(mesh_index)
            .ok_or_else(|| gltf_error(name, format!("mesh {mesh_index}"), "no such mesh"))?;
        for (primitive_index, primitive) in mesh.primitives.iter().enumerate() {
            let context = format!("mesh {mesh_index} primitive {primitive_index}");
            if !matches!(
                primitive.mode,
                MODE_TRIANGLES | MODE_TRIANGLE_STRIP | MODE_TRIANGLE_FAN
            ) {
                skipped += 1;
                continue;
            }
            reader.append_primitive(&context, primitive, &transform, max_vertices, &mut raw)?;
        }
    }
    if skipped > 0 {
        raw.warnings.push(format!(
            "skipped {skipped} gltf primitives that are points or lines"
        ));
    }
    Ok(raw)
}

fn load_buffer<'a>(
    name: &str,
    index: usize,
    buffer: &Buffer,
    bin: Option<&'a [u8]>,
) -> Result<std::borrow::Cow<'a, [u8]>, MeshError> {
    let context = || format!("buffer {index}");
    let data: std::borrow::Cow<'a, [u8]> = match &buffer.uri {
        None if index == 0 => bin
            .ok_or_else(|| gltf_error(name, context(), "no uri and no binary chunk"))?
            .into(),
        None => return Err(gltf_error(name, context(), "no uri")),
        Some(uri) if uri.starts_with("data:") => {
            let (_, payload) = uri
                .split_once(";base64,")
                .ok_or_else(|| gltf_error(name, context(), "data uri is not base64"))?;
            decode_base64(payload)
                .ok_or_else(|| gltf_error(name, context(), "invalid base64 data"))?
                .into()
        }
        Some(uri) => {
            return Err(unsupported(
                name,
                format!("external buffer `{uri}` (upload a .glb or embed the buffers)"),
            ));
        }
    };
    if data.len() < buffer.byte_length {
        return Err(gltf_error(
            name,
            context(),
            format!(
                "byteLength {} but {} bytes present",
                buffer.byte_length,
                data.len()
            ),
        ));
    }
    Ok(data)
}

/// The (mesh, world transform) pairs of the scene, each node visited once.
fn mesh_instances(
    name: &str,
    root: &Root,
    warnings: &mut Vec<String>,
) -> Result<Vec<(usize, DMat4)>, MeshError> {
    let roots: Vec<usize> = match root.scene.or((!root.scenes.is_empty()).then_some(0)) {
        Some(scene) => root
            .scenes
            .get(scene)
            .ok_or_else(|| gltf_error(name, format!("scene {scene}"), "no such scene"))?
            .nodes
            .clone(),
        None if root.nodes.is_empty() => {
            if !root.meshes.is_empty() {
                warnings.push("gltf has no nodes; meshes used untransformed".to_string());
            }
            return Ok((0..root.meshes.len())
                .map(|m| (m, DMat4::IDENTITY))
                .collect());
        }
        None => {
            let mut is_child = vec![false; root.nodes.len()];
            for node in &root.nodes {
                for &child in &node.children {
                    if let Some(flag) = is_child.get_mut(child) {
                        *flag = true;
                    }
                }
            }
            (0..root.nodes.len()).filter(|&n| !is_child[n]).collect()
        }
    };
    let mut visited = vec![false; root.nodes.len()];
    let mut stack: Vec<(usize, DMat4)> =
        roots.iter().rev().map(|&n| (n, DMat4::IDENTITY)).collect();
    let mut instances = Vec::new();
    while let Some((index, parent)) = stack.pop() {
        let context = || format!("node {index}");
        let node = root
            .nodes
            .get(index)
            .ok_or_else(|| gltf_error(name, context(), "no such node"))?;
        let seen = visited
            .get_mut(index)
            .ok_or_else(|| gltf_error(name, context(), "no such node"))?;
        if *seen {
            return Err(gltf_error(
                name,
                context(),
                "node is reached twice (a cycle or a shared child)",
            ));
        }
        *seen = true;
        let world = parent * local_transform(node).map_err(|r| gltf_error(name, context(), r))?;
        if let Some(mesh) = node.mesh {
            instances.push((mesh, world));
        }
        stack.extend(node.children.iter().rev().map(|&c| (c, world)));
    }
    Ok(instances)
}

fn local_transform(node: &Node) -> Result<DMat4, String> {
    let matrix = if let Some(m) = node.matrix {
        DMat4::from_cols_array(&m)
    } else {
        let t = node.translation.map_or(DVec3::ZERO, DVec3::from_array);
        let s = node.scale.map_or(DVec3::ONE, DVec3::from_array);
        let r = match node.rotation {
            Some(q) => {
                let q = DQuat::from_array(q);
                let length = q.length();
                if length.is_nan() || length <= 1e-12 {
                    return Err("rotation quaternion has zero length".to_string());
                }
                q.normalize()
            }
            None => DQuat::IDENTITY,
        };
        DMat4::from_scale_rotation_translation(s, r, t)
    };
    if !matrix.is_finite() {
        return Err("transform is not finite".to_string());
    }
    Ok(matrix)
}

/// Resolves accessors against the loaded buffers.
struct Reader<'a> {
    name: &'a str,
    root: &'a Root,
    buffers: Vec<std::borrow::Cow<'a, [u8]>>,
}

impl Reader<'_> {
    fn append_primitive(
        &self,
        context: &str,
        primitive: &Primitive,
        transform: &DMat4,
        max_vertices: usize,
        raw: &mut RawMesh,
    ) -> Result<(), MeshError> {
        let err = |reason: String| gltf_error(self.name, context.to_string(), reason);
        let &position = primitive
            .attributes
            .get("POSITION")
            .ok_or_else(|| err("no POSITION attribute".to_string()))?;
        let (accessor, bytes, stride) = self.accessor(position, "VEC3", 12)?;
        if accessor.component_type != COMPONENT_F32 {
            return Err(unsupported(
                self.name,
                format!(
                    "{context}: POSITION component type {} (quantised positions)",
                    accessor.component_type
                ),
            ));
        }
        let count = accessor.count;
        let base = raw.positions.len();
        if base.saturating_add(count) > max_vertices {
            return Err(MeshError::TooManyVertices {
                name: self.name.to_string(),
                count: base.saturating_add(count),
                max: max_vertices,
            });
        }
        raw.positions.extend((0..count).map(|i| {
            let at = i * stride;
            let f = |k: usize| {
                let b = &bytes[at + 4 * k..at + 4 * k + 4];
                f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            };
            // Narrowing to f32 is the mesh's storage precision.
            transform
                .transform_point3(DVec3::new(f(0), f(1), f(2)))
                .as_vec3()
        }));

        let indices: Vec<u32> = match primitive.indices {
            Some(index_accessor) => self.indices(index_accessor)?,
            None => (0..count as u32).collect(),
        };
        if let Some(&bad) = indices.iter().find(|&&i| i as usize >= count) {
            return Err(MeshError::FaceIndexOutOfRange {
                name: self.name.to_string(),
                location: context.to_string(),
                index: i64::from(bad),
                vertex_count: count,
            });
        }
        // A mirroring transform flips the winding; swap to keep normals out.
        let mirrored = transform.determinant() < 0.0;
        // `base + count <= max_vertices <= u32::MAX` (checked above and in
        // `load_mesh`), so these casts are exact.
        let base = base as u32;
        let mut push = |a: u32, b: u32, c: u32| {
            let (b, c) = if mirrored { (c, b) } else { (b, c) };
            raw.faces.push([base + a, base + b, base + c]);
        };
        match primitive.mode {
            MODE_TRIANGLE_STRIP => {
                for k in 0..indices.len().saturating_sub(2) {
                    let (a, b, c) = (indices[k], indices[k + 1], indices[k + 2]);
                    if k % 2 == 0 {
                        push(a, b, c)
                    } else {
                        push(b, a, c)
                    }
                }
            }
            MODE_TRIANGLE_FAN => {
                for k in 1..indices.len().saturating_sub(1) {
                    push(indices[0], indices[k], indices[k + 1]);
                }
            }
            _ => {
                for t in indices.chunks_exact(3) {
                    push(t[0], t[1], t[2]);
                }
            }
        }
        Ok(())
    }

    /// Reads an index accessor (unsigned byte, short or int scalars).
    fn indices(&self, index: usize) -> Result<Vec<u32>, MeshError> {
        let accessor = self.root.accessors.get(index);
        let size = match accessor.map(|a| a.component_type) {
            Some(5121) => 1,
            Some(5123) => 2,
            Some(5125) => 4,
            Some(other) => {
                return Err(gltf_error(
                    self.name,
                    format!("accessor {index}"),
                    format!("component type {other} is not an index type"),
                ));
            }
            None => {
                return Err(gltf_error(
                    self.name,
                    format!("accessor {index}"),
                    "no such accessor",
                ));
            }
        };
        let (accessor, bytes, stride) = self.accessor(index, "SCALAR", size)?;
        Ok((0..accessor.count)
            .map(|i| {
                let b = &bytes[i * stride..i * stride + size];
                match size {
                    1 => u32::from(b[0]),
                    2 => u32::from(u16::from_le_bytes([b[0], b[1]])),
                    _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                }
            })
            .collect())
    }

    /// An accessor, the bytes from its first element on, and its stride;
    /// checks that `count` elements of `element_size` bytes fit its view.
    fn accessor(
        &self,
        index: usize,
        kind: &str,
        element_size: usize,
    ) -> Result<(&Accessor, &[u8], usize), MeshError> {
        let err = |reason: String| gltf_error(self.name, format!("accessor {index}"), reason);
        let accessor = self
            .root
            .accessors
            .get(index)
            .ok_or_else(|| err("no such accessor".to_string()))?;
        if accessor.sparse.is_some() {
            return Err(unsupported(self.name, format!("sparse accessor {index}")));
        }
        if accessor.kind != kind {
            return Err(err(format!("type {}, expected {kind}", accessor.kind)));
        }
        let view_index = accessor
            .buffer_view
            .ok_or_else(|| err("no bufferView".to_string()))?;
        let view = self
            .root
            .buffer_views
            .get(view_index)
            .ok_or_else(|| err(format!("bufferView {view_index} does not exist")))?;
        let buffer = self
            .buffers
            .get(view.buffer)
            .ok_or_else(|| err(format!("buffer {} does not exist", view.buffer)))?;
        let view_bytes = view
            .byte_offset
            .checked_add(view.byte_length)
            .and_then(|end| buffer.get(view.byte_offset..end))
            .ok_or_else(|| err(format!("bufferView {view_index} runs past its buffer")))?;
        let stride = view.byte_stride.unwrap_or(element_size);
        if stride < element_size {
            return Err(err(format!(
                "byteStride {stride} < element size {element_size}"
            )));
        }
        let needed = match accessor.count {
            0 => 0,
            n => (n - 1)
                .checked_mul(stride)
                .and_then(|s| s.checked_add(element_size))
                .and_then(|s| s.checked_add(accessor.byte_offset))
                .ok_or_else(|| err("size overflows".to_string()))?,
        };
        if needed > view_bytes.len() {
            return Err(err(format!(
                "{} elements need {needed} bytes, bufferView {view_index} has {}",
                accessor.count,
                view_bytes.len()
            )));
        }
        Ok((
            accessor,
            &view_bytes[accessor.byte_offset.min(view_bytes.len())..],
            stride,
        ))
    }
}
