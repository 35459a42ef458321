//! The binary chunk of a GLB and the `bufferViews`/`accessors` that describe
//! it: every accessor gets its own tightly packed, 4-byte aligned buffer view
//! (so no `byteStride` is needed), and `min`/`max` are computed from the
//! exact `f32` values written, as glTF-Validator compares them bit for bit.

use serde_json::{Value, json};

/// glTF `bufferView.target` for vertex attributes.
pub(crate) const ARRAY_BUFFER: u32 = 34962;
/// glTF `bufferView.target` for indices.
pub(crate) const ELEMENT_ARRAY_BUFFER: u32 = 34963;

const FLOAT: u32 = 5126;
const UNSIGNED_BYTE: u32 = 5121;
const UNSIGNED_SHORT: u32 = 5123;
const UNSIGNED_INT: u32 = 5125;

/// The accessor `type` for `n` components per element.
fn element_type(components: usize) -> &'static str {
    match components {
        1 => "SCALAR",
        2 => "VEC2",
        3 => "VEC3",
        4 => "VEC4",
        _ => "MAT4",
    }
}

#[derive(Default)]
pub(crate) struct BufferBuilder {
    pub(crate) bin: Vec<u8>,
    pub(crate) views: Vec<Value>,
    pub(crate) accessors: Vec<Value>,
}

impl BufferBuilder {
    fn view(&mut self, bytes: impl IntoIterator<Item = u8>, target: Option<u32>) -> usize {
        self.bin.resize(self.bin.len().next_multiple_of(4), 0);
        let offset = self.bin.len();
        self.bin.extend(bytes);
        let mut view =
            json!({ "buffer": 0, "byteOffset": offset, "byteLength": self.bin.len() - offset });
        if let Some(target) = target {
            view["target"] = json!(target);
        }
        self.views.push(view);
        self.views.len() - 1
    }

    fn accessor(
        &mut self,
        view: usize,
        component_type: u32,
        components: usize,
        count: usize,
    ) -> &mut Value {
        self.accessors.push(json!({
            "bufferView": view,
            "componentType": component_type,
            "count": count,
            "type": element_type(components),
        }));
        // Just pushed, so the vector is not empty.
        let last = self.accessors.len() - 1;
        &mut self.accessors[last]
    }

    /// A float accessor of `components` per element. With `bounds`, declares
    /// per-component `min`/`max` (required for POSITION and animation input).
    pub(crate) fn floats(
        &mut self,
        values: &[f32],
        components: usize,
        target: Option<u32>,
        bounds: bool,
    ) -> usize {
        let count = values.len() / components;
        let view = self.view(values.iter().flat_map(|v| v.to_le_bytes()), target);
        let accessor = self.accessor(view, FLOAT, components, count);
        if bounds {
            let mut min = vec![f32::INFINITY; components];
            let mut max = vec![f32::NEG_INFINITY; components];
            for element in values.chunks_exact(components) {
                for (c, &v) in element.iter().enumerate() {
                    min[c] = min[c].min(v);
                    max[c] = max[c].max(v);
                }
            }
            accessor["min"] = json!(min);
            accessor["max"] = json!(max);
        }
        self.accessors.len() - 1
    }

    /// An unsigned byte VEC4 accessor (JOINTS_0).
    pub(crate) fn joints_u8(&mut self, values: &[[u8; 4]]) -> usize {
        let view = self.view(values.iter().flatten().copied(), Some(ARRAY_BUFFER));
        self.accessor(view, UNSIGNED_BYTE, 4, values.len());
        self.accessors.len() - 1
    }

    /// A triangle index accessor: UNSIGNED_SHORT when every index fits below
    /// the primitive-restart value 65535, else UNSIGNED_INT.
    pub(crate) fn indices(&mut self, indices: &[u32], vertex_count: usize) -> usize {
        let (view, component_type) = if vertex_count < usize::from(u16::MAX) {
            // Every index is below vertex_count < 65535, so it fits in u16.
            let bytes = indices.iter().flat_map(|&i| (i as u16).to_le_bytes());
            (self.view(bytes, Some(ELEMENT_ARRAY_BUFFER)), UNSIGNED_SHORT)
        } else {
            let bytes = indices.iter().flat_map(|&i| i.to_le_bytes());
            (self.view(bytes, Some(ELEMENT_ARRAY_BUFFER)), UNSIGNED_INT)
        };
        self.accessor(view, component_type, 1, indices.len());
        self.accessors.len() - 1
    }
}
