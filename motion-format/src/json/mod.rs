//! The omomo motion JSON file (`"format": "omomo-motion", "version": 1`),
//! schema `schemas/motion.schema.json`, and its JSON Lines variant
//! ([`write_jsonl`], [`read_jsonl`], in [`jsonl`]).
//!
//! One document holds the frame rate, the skeleton (joint names, parents,
//! rest offsets), every per-frame channel as one flat number array
//! (frame-major, then joint, then component), the object track with a
//! reference to its mesh (name, vertex and face counts, optional URI, and by
//! default the mesh itself), the synthesis options and the model id.
//! Quaternions are `x, y, z, w`; the frame is the internal one (metres, z up).
//!
//! Numbers are rounded so that a 10-minute capture stays manageable:
//! positions, translations, offsets and vertices to 4 decimals (0.1 mm),
//! quaternions to 5 decimals. A 10-minute 30 fps motion (18 000 frames) with a
//! 1 734-vertex object is 34 MB of JSON, 9.5 MB deflated (the JSON Lines
//! variant: 37 MB, 10.8 MB deflated), written in about 0.6 s on one core
//! (`benches/write_formats.rs`).
//!
//! Round trip: reading a file and writing it again gives the same bytes,
//! because every written number is the shortest decimal of a rounded value and
//! parsing it back to `f32` and rounding again lands on the same decimal (true
//! for coordinates below ~800 m, where the `f32` spacing is under 0.05 mm).
//! Reading does not recompute anything: local and global rotations are kept
//! as stored.

pub mod jsonl;

use std::io::{BufWriter, Write};

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize, Serializer};

pub use jsonl::{read_jsonl, write_jsonl};

use crate::error::MotionError;
use crate::motion::{HandContact, HumanMotion, MotionMetadata, ObjectAnimation};
use crate::skeleton::{JOINT_COUNT, JOINT_NAMES, PARENTS, ROTATED_JOINT_COUNT, Skeleton};

/// The `format` field of every motion file.
pub const FORMAT_NAME: &str = "omomo-motion";
/// The schema version this crate writes and reads.
pub const FORMAT_VERSION: u64 = 1;

/// Scale for 4 decimals: positions, translations, offsets, vertices.
pub(crate) const POSITION_SCALE: f64 = 1e4;
/// Scale for 5 decimals: quaternion components.
pub(crate) const QUAT_SCALE: f64 = 1e5;

/// How [`write_json_with`] stores the object mesh.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JsonOptions {
    /// Written as `object.mesh.uri`, e.g. the URL the server serves the mesh
    /// at. Reading drops it (the motion has no place for it).
    pub object_mesh_uri: Option<String>,
    /// Leave the vertices and faces out (only the counts and the URI are
    /// written). The motion read back from such a file has an empty mesh.
    pub omit_object_mesh: bool,
}

/// `x` rounded to `1/scale`, as the f64 whose shortest decimal is the rounded
/// number (and never `-0`).
pub(crate) fn round(x: f32, scale: f64) -> f64 {
    (f64::from(x) * scale).round() / scale + 0.0
}

/// A flat array of rounded numbers, serialized straight from the motion's
/// vectors without copying: positions to 4 decimals, quaternions to 5.
#[derive(Clone, Copy)]
pub(crate) enum Flat<'a> {
    /// `x, y, z` per vector, 4 decimals.
    Vec3s(&'a [Vec3]),
    /// `x, y, z, w` per quaternion, 5 decimals.
    Quats(&'a [Quat]),
}

impl Serialize for Flat<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match *self {
            Flat::Vec3s(v) => serializer.collect_seq(
                v.iter()
                    .flat_map(|p| p.to_array())
                    .map(|x| round(x, POSITION_SCALE)),
            ),
            Flat::Quats(q) => serializer.collect_seq(
                q.iter()
                    .flat_map(|q| q.to_array())
                    .map(|x| round(x, QUAT_SCALE)),
            ),
        }
    }
}

/// The skeleton block, shared with the JSON Lines header.
#[derive(Serialize, Deserialize)]
pub(crate) struct SkeletonV1<N> {
    pub(crate) joint_names: Vec<String>,
    pub(crate) parents: Vec<i32>,
    pub(crate) rest_offsets: N,
}

/// The object mesh reference, shared with the JSON Lines header.
#[derive(Serialize, Deserialize)]
pub(crate) struct MeshRefV1<N, F> {
    pub(crate) name: String,
    pub(crate) vertex_count: usize,
    pub(crate) face_count: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) uri: Option<String>,
    #[serde(default = "none", skip_serializing_if = "Option::is_none")]
    pub(crate) vertices: Option<N>,
    #[serde(default = "none", skip_serializing_if = "Option::is_none")]
    pub(crate) faces: Option<F>,
}

fn none<T>() -> Option<T> {
    None
}

#[derive(Serialize, Deserialize)]
struct ChannelsV1<N> {
    joint_positions: N,
    global_rotations: N,
    local_rotations: N,
    root_translation: N,
    contact_left: Vec<u8>,
    contact_right: Vec<u8>,
}

#[derive(Serialize, Deserialize)]
struct ObjectV1<N, F> {
    name: String,
    mesh: MeshRefV1<N, F>,
    rotations: N,
    translations: N,
}

/// The whole document. Writing uses [`Flat`] views (`N`) and face slices
/// (`F`); reading uses plain vectors.
#[derive(Serialize, Deserialize)]
struct MotionFileV1<N, F> {
    format: String,
    version: u64,
    fps: f32,
    frame_count: usize,
    model_id: String,
    sample_index: u32,
    options: serde_json::Value,
    skeleton: SkeletonV1<N>,
    channels: ChannelsV1<N>,
    #[serde(default = "none", skip_serializing_if = "Option::is_none")]
    object: Option<ObjectV1<N, F>>,
}

pub(crate) type ReadMesh = MeshRefV1<Vec<f32>, Vec<u32>>;

pub(crate) fn skeleton_block(skeleton: &Skeleton) -> SkeletonV1<Flat<'_>> {
    SkeletonV1 {
        joint_names: JOINT_NAMES.iter().map(|s| (*s).to_owned()).collect(),
        parents: PARENTS.to_vec(),
        rest_offsets: Flat::Vec3s(&skeleton.rest_offsets),
    }
}

pub(crate) fn mesh_block<'a>(
    object: &'a ObjectAnimation,
    options: &JsonOptions,
) -> MeshRefV1<Flat<'a>, &'a [u32]> {
    let embed = !options.omit_object_mesh;
    MeshRefV1 {
        name: object.name.clone(),
        vertex_count: object.vertices.len(),
        face_count: object.faces.len(),
        uri: options.object_mesh_uri.clone(),
        vertices: embed.then_some(Flat::Vec3s(&object.vertices)),
        faces: embed.then_some(object.faces.as_flattened()),
    }
}

pub(crate) fn contact_labels(motion: &HumanMotion, pick: fn(&HandContact) -> bool) -> Vec<u8> {
    motion.contacts.iter().map(|c| u8::from(pick(c))).collect()
}

/// Writes `motion` as one JSON document with the default [`JsonOptions`]
/// (mesh embedded, no URI).
pub fn write_json(motion: &HumanMotion, out: &mut impl Write) -> Result<(), MotionError> {
    write_json_with(motion, &JsonOptions::default(), out)
}

/// Writes `motion` as one JSON document.
pub fn write_json_with(
    motion: &HumanMotion,
    options: &JsonOptions,
    out: &mut impl Write,
) -> Result<(), MotionError> {
    motion.validate()?;
    let doc = MotionFileV1 {
        format: FORMAT_NAME.to_owned(),
        version: FORMAT_VERSION,
        fps: motion.fps,
        frame_count: motion.frame_count(),
        model_id: motion.metadata.model_id.clone(),
        sample_index: motion.metadata.sample_index,
        options: motion.metadata.options.clone(),
        skeleton: skeleton_block(&motion.skeleton),
        channels: ChannelsV1 {
            joint_positions: Flat::Vec3s(motion.joint_positions.as_flattened()),
            global_rotations: Flat::Quats(motion.global_rotations.as_flattened()),
            local_rotations: Flat::Quats(motion.local_rotations.as_flattened()),
            root_translation: Flat::Vec3s(&motion.root_translation),
            contact_left: contact_labels(motion, |c| c.left),
            contact_right: contact_labels(motion, |c| c.right),
        },
        object: motion.object.as_ref().map(|o| ObjectV1 {
            name: o.name.clone(),
            mesh: mesh_block(o, options),
            rotations: Flat::Quats(&o.rotations),
            translations: Flat::Vec3s(&o.translations),
        }),
    };
    let mut buffered = BufWriter::with_capacity(1 << 16, out);
    serde_json::to_writer(&mut buffered, &doc).map_err(json_write_error)?;
    buffered
        .flush()
        .map_err(MotionError::io("writing motion json"))
}

pub(crate) fn json_write_error(e: serde_json::Error) -> MotionError {
    MotionError::Io {
        context: "writing motion json",
        source: e.into(),
    }
}

/// Reads a motion JSON document written by [`write_json`] (or any producer
/// following `schemas/motion.schema.json`).
pub fn read_json(bytes: &[u8]) -> Result<HumanMotion, MotionError> {
    let doc: MotionFileV1<Vec<f32>, Vec<u32>> = serde_json::from_slice(bytes).map_err(|e| {
        // A document of another format or version may not match our field
        // layout at all; report its header when that is readable.
        unsupported_header(bytes).unwrap_or_else(|| json_syntax(&e))
    })?;
    check_header(&doc.format, doc.version)?;
    let frames = doc.frame_count;
    let ch = &doc.channels;
    // Channels first, so a wrong frame count is reported on them.
    let skeleton = read_skeleton(&doc.skeleton)?;
    let joint_positions = group(flat(
        &ch.joint_positions,
        3,
        "channels.joint_positions",
        frames.saturating_mul(JOINT_COUNT),
        Vec3::from_slice,
    )?);
    let global_rotations = group(flat(
        &ch.global_rotations,
        4,
        "channels.global_rotations",
        frames.saturating_mul(ROTATED_JOINT_COUNT),
        Quat::from_slice,
    )?);
    let local_rotations = group(flat(
        &ch.local_rotations,
        4,
        "channels.local_rotations",
        frames.saturating_mul(ROTATED_JOINT_COUNT),
        Quat::from_slice,
    )?);
    let root_translation = flat(
        &ch.root_translation,
        3,
        "channels.root_translation",
        frames,
        Vec3::from_slice,
    )?;
    let contacts = read_contacts(&ch.contact_left, &ch.contact_right, frames)?;
    let object = match &doc.object {
        None => None,
        Some(o) => {
            let (vertices, faces) = read_object_mesh(&o.mesh)?;
            Some(ObjectAnimation {
                name: o.name.clone(),
                rotations: flat(
                    &o.rotations,
                    4,
                    "object.rotations",
                    frames,
                    Quat::from_slice,
                )?,
                translations: flat(
                    &o.translations,
                    3,
                    "object.translations",
                    frames,
                    Vec3::from_slice,
                )?,
                vertices,
                faces,
            })
        }
    };
    let motion = HumanMotion {
        fps: doc.fps,
        skeleton,
        joint_positions,
        global_rotations,
        local_rotations,
        root_translation,
        contacts,
        object,
        metadata: MotionMetadata {
            model_id: doc.model_id,
            sample_index: doc.sample_index,
            options: doc.options,
        },
    };
    motion.validate()?;
    Ok(motion)
}

pub(crate) fn json_syntax(e: &serde_json::Error) -> MotionError {
    MotionError::JsonSyntax {
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    }
}

/// The header error for a document whose `format`/`version` are readable but
/// not ours; `None` when the header is ours or unreadable.
pub(crate) fn unsupported_header(bytes: &[u8]) -> Option<MotionError> {
    #[derive(Deserialize)]
    struct Header {
        format: String,
        version: u64,
    }
    let header: Header = serde_json::from_slice(bytes).ok()?;
    check_header(&header.format, header.version).err()
}

pub(crate) fn check_header(format: &str, version: u64) -> Result<(), MotionError> {
    if format == FORMAT_NAME && version == FORMAT_VERSION {
        Ok(())
    } else {
        Err(MotionError::JsonUnsupported {
            format: format.to_owned(),
            version,
        })
    }
}

pub(crate) fn field_error(field: &str, expected: String, found: String) -> MotionError {
    MotionError::JsonField {
        field: field.to_owned(),
        expected,
        found,
    }
}

pub(crate) fn read_skeleton(block: &SkeletonV1<Vec<f32>>) -> Result<Skeleton, MotionError> {
    if block.joint_names != JOINT_NAMES {
        return Err(field_error(
            "skeleton.joint_names",
            format!("the joints24 names {JOINT_NAMES:?}"),
            format!("{:?}", block.joint_names),
        ));
    }
    if block.parents != PARENTS {
        return Err(field_error(
            "skeleton.parents",
            format!("{PARENTS:?}"),
            format!("{:?}", block.parents),
        ));
    }
    let offsets = flat(
        &block.rest_offsets,
        3,
        "skeleton.rest_offsets",
        JOINT_COUNT,
        Vec3::from_slice,
    )?;
    let mut rest_offsets = [Vec3::ZERO; JOINT_COUNT];
    rest_offsets.copy_from_slice(&offsets);
    Ok(Skeleton { rest_offsets })
}

/// The embedded mesh, or an empty one when the file only references it.
pub(crate) fn read_object_mesh(mesh: &ReadMesh) -> Result<(Vec<Vec3>, Vec<[u32; 3]>), MotionError> {
    let vertices = match &mesh.vertices {
        Some(v) => flat(
            v,
            3,
            "object.mesh.vertices",
            mesh.vertex_count,
            Vec3::from_slice,
        )?,
        None => Vec::new(),
    };
    let faces = match &mesh.faces {
        Some(f) => flat(f, 3, "object.mesh.faces", mesh.face_count, |s| {
            [s[0], s[1], s[2]]
        })?,
        None => Vec::new(),
    };
    Ok((vertices, faces))
}

pub(crate) fn read_contacts(
    left: &[u8],
    right: &[u8],
    frames: usize,
) -> Result<Vec<HandContact>, MotionError> {
    for (field, labels) in [
        ("channels.contact_left", left),
        ("channels.contact_right", right),
    ] {
        if labels.len() != frames {
            return Err(field_error(
                field,
                format!("{frames} labels"),
                labels.len().to_string(),
            ));
        }
        if let Some(bad) = labels.iter().find(|&&l| l > 1) {
            return Err(field_error(
                field,
                "labels 0 or 1".to_owned(),
                bad.to_string(),
            ));
        }
    }
    Ok(left
        .iter()
        .zip(right)
        .map(|(&l, &r)| HandContact {
            left: l == 1,
            right: r == 1,
        })
        .collect())
}

/// Splits a flat array into `count` items of `k` numbers each.
pub(crate) fn flat<E: Copy, T>(
    values: &[E],
    k: usize,
    field: &str,
    count: usize,
    make: impl Fn(&[E]) -> T,
) -> Result<Vec<T>, MotionError> {
    if Some(values.len()) != count.checked_mul(k) {
        return Err(field_error(
            field,
            format!("{count} × {k} numbers"),
            format!("{} numbers", values.len()),
        ));
    }
    Ok(values.chunks_exact(k).map(make).collect())
}

/// Groups per-joint items into per-frame arrays; `items.len()` is a multiple
/// of `J` (checked by [`flat`]).
pub(crate) fn group<T: Copy + Default, const J: usize>(items: Vec<T>) -> Vec<[T; J]> {
    items
        .chunks_exact(J)
        .map(|c| {
            let mut frame = [T::default(); J];
            frame.copy_from_slice(c);
            frame
        })
        .collect()
}
