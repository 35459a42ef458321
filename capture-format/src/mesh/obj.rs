//! Wavefront OBJ through `tobj`: polygons are fan-triangulated, points and
//! lines ignored, and every object/group in the file merged into one mesh.
//! Materials are not loaded (a mesh upload is one file, and only geometry
//! matters for the object track).
//!
//! The text is first reduced to what geometry needs — positions (`v x y z`,
//! or `v x y z w`), faces with position indices only, and object/group
//! names — with one output line per input line so line numbers still match.
//! That keeps texture-coordinate and normal indices, which `tobj` multiplies
//! without overflow checks, away from it (a huge `vt` index panicked it),
//! and spares it building maps for attributes we drop anyway.
//!
//! `tobj` reports errors without a position, so for an out-of-range face
//! index (the error a user can fix) we rescan the text to name the line.

use glam::Vec3;

use super::{MeshError, RawMesh};

/// Parses OBJ bytes into a raw mesh in the file's axes and units.
pub(super) fn parse(name: &str, bytes: &[u8], max_vertices: usize) -> Result<RawMesh, MeshError> {
    let obj_error = |reason: String| MeshError::Obj {
        name: name.to_string(),
        reason,
    };
    let text =
        std::str::from_utf8(bytes).map_err(|e| obj_error(format!("not valid UTF-8 text ({e})")))?;
    // tobj loads everything before we can look at it: the vertex count from
    // the geometry pass refuses an oversized file before it is materialised.
    let (geometry, declared) = geometry_only(text);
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
    let mut reader = geometry.as_bytes();
    let loaded = tobj::load_obj_buf(&mut reader, &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    });
    let (models, _materials) = match loaded {
        Ok(loaded) => loaded,
        Err(tobj::LoadError::FaceVertexOutOfBounds) => {
            return Err(locate_bad_face(name, text)
                .unwrap_or_else(|| obj_error("face vertex index out of bounds".to_string())));
        }
        Err(e) => return Err(obj_error(e.to_string())),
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

/// The geometry lines of an OBJ text (see the module docs) and the number
/// of `v` lines. Dropped lines become empty lines.
fn geometry_only(text: &str) -> (String, usize) {
    let mut out = String::with_capacity(text.len());
    let mut vertices = 0;
    for line in text.lines() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                vertices += 1;
                let coords: Vec<&str> = words.collect();
                // `v x y z w` keeps its weight; `v x y z r g b` drops colours.
                let keep = if coords.len() == 4 {
                    4
                } else {
                    coords.len().min(3)
                };
                out.push('v');
                for c in &coords[..keep] {
                    out.push(' ');
                    out.push_str(c);
                }
            }
            Some(keyword @ ("f" | "o" | "g")) => {
                out.push_str(keyword);
                for word in words {
                    out.push(' ');
                    // `v/vt/vn` → `v`: only the position index matters.
                    out.push_str(word.split('/').next().unwrap_or(word));
                }
            }
            _ => {}
        }
        out.push('\n');
    }
    (out, vertices)
}

/// Finds the first face whose position index is out of range, for an error
/// that names the line.
fn locate_bad_face(name: &str, text: &str) -> Option<MeshError> {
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
