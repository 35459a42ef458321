//! Wavefront OBJ through `tobj`: polygons are fan-triangulated, points and
//! lines ignored, and every object/group in the file merged into one mesh.
//! Materials are not loaded (a mesh upload is one file, and only geometry
//! matters for the object track).
//!
//! `tobj` reports errors without a position, so on the two errors a user can
//! fix (an out-of-range face index) we rescan the text to point at the line.

use glam::Vec3;

use super::{MeshError, RawMesh};

/// Parses OBJ bytes into a raw mesh in the file's axes and units.
pub(super) fn parse(name: &str, bytes: &[u8], max_vertices: usize) -> Result<RawMesh, MeshError> {
    // tobj loads everything before we can look at it: count `v` lines first
    // so an oversized file is refused before it is materialised.
    let declared = count_vertex_lines(bytes);
    if declared > max_vertices {
        return Err(MeshError::TooManyVertices {
            name: name.to_string(),
            count: declared,
            max: max_vertices,
        });
    }
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let mut reader = bytes;
    let loaded = tobj::load_obj_buf(&mut reader, &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    });
    let (models, _materials) = match loaded {
        Ok(loaded) => loaded,
        Err(tobj::LoadError::FaceVertexOutOfBounds) => {
            return Err(
                locate_bad_face(name, bytes).unwrap_or_else(|| MeshError::Obj {
                    name: name.to_string(),
                    reason: "face vertex index out of bounds".to_string(),
                }),
            );
        }
        Err(tobj::LoadError::ReadError) => {
            return Err(MeshError::Obj {
                name: name.to_string(),
                reason: "the file is not valid UTF-8 text".to_string(),
            });
        }
        Err(e) => {
            return Err(MeshError::Obj {
                name: name.to_string(),
                reason: e.to_string(),
            });
        }
    };

    let mut raw = RawMesh::default();
    for model in &models {
        let mesh = &model.mesh;
        let base = raw.positions.len();
        raw.positions.extend(
            mesh.positions
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0], p[1], p[2])),
        );
        // tobj re-indexes each model to the vertices it uses, so indices are
        // model-local and need the running offset.
        let base = u32::try_from(base).map_err(|_| MeshError::TooManyVertices {
            name: name.to_string(),
            count: base,
            max: max_vertices,
        })?;
        raw.faces.extend(
            mesh.indices
                .chunks_exact(3)
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }
    if raw.positions.is_empty() && declared > 0 {
        // tobj keeps only vertices that faces use; with no faces, report the
        // vertices the file does have so the error says "no faces".
        return Err(MeshError::NoFaces {
            name: name.to_string(),
            vertices: declared,
        });
    }
    if models.len() > 1 {
        raw.warnings.push(format!(
            "merged {} obj objects/groups into one mesh",
            models.len()
        ));
    }
    Ok(raw)
}

/// Number of `v` (position) lines.
fn count_vertex_lines(bytes: &[u8]) -> usize {
    bytes
        .split(|&b| b == b'\n')
        .filter(|line| {
            let line = line.trim_ascii_start();
            line.len() > 1 && line[0] == b'v' && line[1].is_ascii_whitespace()
        })
        .count()
}

/// Finds the first face whose position index is out of range, for an error
/// that names the line.
fn locate_bad_face(name: &str, bytes: &[u8]) -> Option<MeshError> {
    let text = std::str::from_utf8(bytes).ok()?;
    let mut vertices: i64 = 0;
    for (line_index, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => vertices += 1,
            Some("f") => {
                for word in words {
                    let index: i64 = word.split('/').next()?.parse().ok()?;
                    // OBJ indices are 1-based; negative ones count back from
                    // the latest vertex.
                    let resolved = if index < 0 {
                        vertices + index
                    } else {
                        index - 1
                    };
                    if !(0..vertices).contains(&resolved) {
                        return Some(MeshError::FaceIndexOutOfRange {
                            name: name.to_string(),
                            location: format!("line {}", line_index + 1),
                            index,
                            vertex_count: vertices as usize,
                        });
                    }
                }
            }
            _ => {}
        }
    }
    None
}
