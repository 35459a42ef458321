//! Skinned, animated glTF 2.0 binary (GLB) export, [`write_glb`], following
//! the glTF-Validator rules collected in `shared/spec/ecosystem.md` §3 (the
//! tests run the Khronos validator and require 0 errors and 0 warnings).
//!
//! Layout of the file:
//! - **y up, metres** (glTF's frame): every position, offset and rotation is
//!   converted from the internal z-up frame at this boundary
//!   ([`crate::rotation::INTERNAL_TO_Y_UP`]); the body faces +z.
//! - Nodes `0..24`: the joints24 skeleton, named as [`crate::JOINT_NAMES`],
//!   each with its rest offset from the motion's own skeleton as
//!   `translation` and no rest rotation; `pelvis` is a scene root.
//! - Node 24, `body`: the skinned body of [`crate::body_mesh`] (capsules around the bones), at the scene root
//!   with no transform (as the validator requires); `skins[0]` lists the 24
//!   joint nodes, `skeleton` = `pelvis`, with inverse bind matrices of the
//!   rest pose.
//! - Node 25 (when the motion has an object): the rigid object mesh, with its
//!   own translation/rotation channels.
//! - One animation, `motion`: one shared time accessor (seconds, with
//!   `min`/`max`), LINEAR samplers, `translation` of the pelvis and `rotation`
//!   of the 22 rotated joints (unit quaternions, sign-continuous), plus the
//!   object's translation and rotation.
//! - `asset.extras.omomo` carries the model id, sample index and options.

mod buffer;

use std::io::Write;

use glam::{Mat4, Quat, Vec3};
use serde_json::{Value, json};

use self::buffer::{ARRAY_BUFFER, BufferBuilder};
use crate::body_mesh::BodyMesh;
use crate::error::MotionError;
use crate::motion::{HumanMotion, ObjectAnimation};
use crate::rotation::{make_hemisphere_continuous, rotation_z_up_to_y_up, z_up_to_y_up};
use crate::skeleton::{JOINT_COUNT, JOINT_NAMES, PARENTS, ROTATED_JOINT_COUNT};

fn flat_vec3(v: impl IntoIterator<Item = Vec3>) -> Vec<f32> {
    v.into_iter().flat_map(|p| p.to_array()).collect()
}

fn flat_quat(q: impl IntoIterator<Item = Quat>) -> Vec<f32> {
    q.into_iter().flat_map(|q| q.to_array()).collect()
}

/// Unit, y-up, sign-continuous rotation samples.
fn rotation_samples(q: impl Iterator<Item = Quat>) -> Vec<f32> {
    let mut samples: Vec<Quat> = q.map(|q| rotation_z_up_to_y_up(q).normalize()).collect();
    make_hemisphere_continuous(&mut samples);
    flat_quat(samples)
}

/// Vertex normals of a rigid mesh (area-weighted); vertices that no
/// triangle uses get +y, so every normal is a unit vector.
fn mesh_normals(vertices: &[Vec3], faces: &[[u32; 3]]) -> Vec<Vec3> {
    let mut normals = vec![Vec3::ZERO; vertices.len()];
    for face in faces {
        let [a, b, c] = face.map(|i| i as usize);
        let n = (vertices[b] - vertices[a]).cross(vertices[c] - vertices[a]);
        for v in [a, b, c] {
            normals[v] += n;
        }
    }
    normals
        .into_iter()
        .map(|n| n.try_normalize().unwrap_or(Vec3::Y))
        .collect()
}

fn material(name: &str, rgba: [f32; 4]) -> Value {
    json!({
        "name": name,
        "pbrMetallicRoughness": { "baseColorFactor": rgba, "metallicFactor": 0.0, "roughnessFactor": 0.8 }
    })
}

struct Document {
    buffer: BufferBuilder,
    nodes: Vec<Value>,
    meshes: Vec<Value>,
    materials: Vec<Value>,
    samplers: Vec<Value>,
    channels: Vec<Value>,
}

impl Document {
    /// Adds a LINEAR sampler over the shared `time` accessor and a channel
    /// driving `path` of `node`.
    fn animate(&mut self, time: usize, node: usize, path: &str, values: &[f32], components: usize) {
        let output = self.buffer.floats(values, components, None, false);
        self.samplers
            .push(json!({ "input": time, "output": output, "interpolation": "LINEAR" }));
        self.channels.push(
            json!({ "sampler": self.samplers.len() - 1, "target": { "node": node, "path": path } }),
        );
    }

    fn skeleton_nodes(&mut self, motion: &HumanMotion) {
        for (j, name) in JOINT_NAMES.iter().enumerate() {
            let children: Vec<usize> = (0..JOINT_COUNT)
                .filter(|&c| PARENTS[c] == j as i32)
                .collect();
            let translation = if j == 0 {
                z_up_to_y_up(motion.root_translation[0])
            } else {
                z_up_to_y_up(motion.skeleton.rest_offsets[j])
            };
            let mut node = json!({ "name": name, "translation": translation.to_array() });
            if j < ROTATED_JOINT_COUNT {
                let q = rotation_z_up_to_y_up(motion.local_rotations[0][j]).normalize();
                node["rotation"] = json!(q.to_array());
            }
            if !children.is_empty() {
                node["children"] = json!(children);
            }
            self.nodes.push(node);
        }
    }

    /// Adds the skinned body node and returns its skin, or `None` when the
    /// skeleton is so degenerate (all joints coincident) that no body shape
    /// can be built.
    fn body(&mut self, motion: &HumanMotion) -> Option<Value> {
        let mesh = BodyMesh::new(&motion.skeleton);
        if mesh.positions.is_empty() {
            return None;
        }
        let positions: Vec<Vec3> = mesh.positions.iter().map(|&p| z_up_to_y_up(p)).collect();
        let normals: Vec<Vec3> = mesh.normals.iter().map(|&n| z_up_to_y_up(n)).collect();
        let position = self
            .buffer
            .floats(&flat_vec3(positions), 3, Some(ARRAY_BUFFER), true);
        let normal = self
            .buffer
            .floats(&flat_vec3(normals), 3, Some(ARRAY_BUFFER), false);
        let joints = self.buffer.joints_u8(&mesh.joints);
        let weights: Vec<f32> = mesh.weights.iter().flatten().copied().collect();
        let weights = self.buffer.floats(&weights, 4, Some(ARRAY_BUFFER), false);
        let indices = self.buffer.indices(&mesh.indices, mesh.positions.len());
        self.materials
            .push(material("body", [0.62, 0.66, 0.74, 1.0]));
        self.meshes.push(json!({
            "name": "body",
            "primitives": [{
                "attributes": { "POSITION": position, "NORMAL": normal, "JOINTS_0": joints, "WEIGHTS_0": weights },
                "indices": indices,
                "material": self.materials.len() - 1,
            }]
        }));
        self.nodes
            .push(json!({ "name": "body", "mesh": self.meshes.len() - 1, "skin": 0 }));

        // The bind pose is the rest pose: joints are only translated there.
        let rest = motion.skeleton.rest_positions();
        let ibm: Vec<f32> = rest
            .iter()
            .flat_map(|&p| Mat4::from_translation(-z_up_to_y_up(p)).to_cols_array())
            .collect();
        let ibm = self.buffer.floats(&ibm, 16, None, false);
        Some(
            json!({ "name": "joints24", "inverseBindMatrices": ibm, "joints": (0..JOINT_COUNT).collect::<Vec<_>>(), "skeleton": 0 }),
        )
    }

    /// Adds the object node and its animation channels; returns its index.
    fn object(&mut self, object: &ObjectAnimation, time: usize) -> usize {
        let translation = z_up_to_y_up(object.translations[0]);
        let rotation = rotation_z_up_to_y_up(object.rotations[0]).normalize();
        let mut node = json!({
            "name": object.name,
            "translation": translation.to_array(),
            "rotation": rotation.to_array(),
        });
        if !object.vertices.is_empty() && !object.faces.is_empty() {
            let vertices: Vec<Vec3> = object.vertices.iter().map(|&v| z_up_to_y_up(v)).collect();
            let normals = mesh_normals(&vertices, &object.faces);
            let position = self
                .buffer
                .floats(&flat_vec3(vertices), 3, Some(ARRAY_BUFFER), true);
            let normal = self
                .buffer
                .floats(&flat_vec3(normals), 3, Some(ARRAY_BUFFER), false);
            let indices = self
                .buffer
                .indices(object.faces.as_flattened(), object.vertices.len());
            self.materials
                .push(material(&object.name, [0.85, 0.55, 0.25, 1.0]));
            self.meshes.push(json!({
                "name": object.name,
                "primitives": [{
                    "attributes": { "POSITION": position, "NORMAL": normal },
                    "indices": indices,
                    "material": self.materials.len() - 1,
                }]
            }));
            node["mesh"] = json!(self.meshes.len() - 1);
        }
        let object_node = self.nodes.len();
        self.nodes.push(node);
        let translations = flat_vec3(object.translations.iter().map(|&t| z_up_to_y_up(t)));
        self.animate(time, object_node, "translation", &translations, 3);
        let rotations = rotation_samples(object.rotations.iter().copied());
        self.animate(time, object_node, "rotation", &rotations, 4);
        object_node
    }
}

/// Writes `motion` as a GLB file (see the module doc for the layout).
pub fn write_glb(motion: &HumanMotion, out: &mut impl Write) -> Result<(), MotionError> {
    motion.validate()?;
    if motion.frame_count() == 0 {
        return Err(MotionError::EmptyMotion { format: "glb" });
    }
    let mut doc = Document {
        buffer: BufferBuilder::default(),
        nodes: Vec::new(),
        meshes: Vec::new(),
        materials: Vec::new(),
        samplers: Vec::new(),
        channels: Vec::new(),
    };
    doc.skeleton_nodes(motion);
    let skin = doc.body(motion);

    let fps = f64::from(motion.fps);
    // Times in f64 then rounded once, so they are strictly increasing.
    let times: Vec<f32> = (0..motion.frame_count())
        .map(|i| (i as f64 / fps) as f32)
        .collect();
    let time = doc.buffer.floats(&times, 1, None, true);
    let root = flat_vec3(motion.root_translation.iter().map(|&p| z_up_to_y_up(p)));
    doc.animate(time, 0, "translation", &root, 3);
    for j in 0..ROTATED_JOINT_COUNT {
        let rotations = rotation_samples(motion.local_rotations.iter().map(|frame| frame[j]));
        doc.animate(time, j, "rotation", &rotations, 4);
    }
    let mut scene_nodes = vec![0];
    if skin.is_some() {
        // The body node was pushed right after the joints.
        scene_nodes.push(JOINT_COUNT);
    }
    if let Some(object) = &motion.object {
        scene_nodes.push(doc.object(object, time));
    }

    let bin_len = doc.buffer.bin.len().next_multiple_of(4);
    let mut gltf = json!({
        "asset": {
            "version": "2.0",
            "generator": concat!("omomo motion-format ", env!("CARGO_PKG_VERSION")),
            "extras": { "omomo": {
                "model_id": motion.metadata.model_id,
                "sample_index": motion.metadata.sample_index,
                "options": motion.metadata.options,
                "fps": motion.fps,
            } },
        },
        "scene": 0,
        "scenes": [{ "name": "motion", "nodes": scene_nodes }],
        "nodes": doc.nodes,
        "animations": [{ "name": "motion", "samplers": doc.samplers, "channels": doc.channels }],
        "buffers": [{ "byteLength": bin_len }],
        "bufferViews": doc.buffer.views,
        "accessors": doc.buffer.accessors,
    });
    // glTF forbids empty top-level arrays, so these appear only when used.
    if !doc.meshes.is_empty() {
        gltf["meshes"] = json!(doc.meshes);
        gltf["materials"] = json!(doc.materials);
    }
    if let Some(skin) = skin {
        gltf["skins"] = json!([skin]);
    }
    let mut json_chunk = serde_json::to_vec(&gltf).map_err(|e| MotionError::Io {
        context: "writing glb json chunk",
        source: e.into(),
    })?;
    json_chunk.resize(json_chunk.len().next_multiple_of(4), b' ');
    let mut bin = doc.buffer.bin;
    bin.resize(bin_len, 0);

    let total = 12 + 8 + json_chunk.len() as u64 + 8 + bin.len() as u64;
    if total > u64::from(u32::MAX) {
        return Err(MotionError::GlbTooLarge {
            what: "file",
            size: total,
            limit: u64::from(u32::MAX),
        });
    }
    // Lengths were checked against u32::MAX just above.
    let header = [
        *b"glTF",
        2u32.to_le_bytes(),
        (total as u32).to_le_bytes(),
        (json_chunk.len() as u32).to_le_bytes(),
        *b"JSON",
    ];
    let bin_header = [(bin.len() as u32).to_le_bytes(), *b"BIN\0"];
    (|| {
        out.write_all(header.as_flattened())?;
        out.write_all(&json_chunk)?;
        out.write_all(bin_header.as_flattened())?;
        out.write_all(&bin)?;
        out.flush()
    })()
    .map_err(MotionError::io("writing glb"))
}
