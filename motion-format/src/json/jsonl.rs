//! The JSON Lines variant of the motion file, for streaming: line 1 is a
//! header (everything but the per-frame channels, `"encoding": "jsonl"`), then
//! one line per frame with that frame's channels. Numbers are rounded as in
//! the single-document file, and a read–write round trip is byte-identical.
//!
//! ```text
//! {"format":"omomo-motion","version":1,"encoding":"jsonl","fps":30.0,"frame_count":2,...}
//! {"frame":0,"joint_positions":[...72],"global_rotations":[...88],"local_rotations":[...88],"root_translation":[x,y,z],"contact":[0,1],"object_rotation":[x,y,z,w],"object_translation":[x,y,z]}
//! ```

use std::io::{BufWriter, Write};

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::{
    FORMAT_NAME, FORMAT_VERSION, Flat, JsonOptions, MeshRefV1, ReadMesh, SkeletonV1, check_header,
    field_error, flat, group, json_syntax, json_write_error, mesh_block, read_contacts,
    read_object_mesh, read_skeleton, skeleton_block, unsupported_header,
};
use crate::error::MotionError;
use crate::motion::{HumanMotion, MotionMetadata, ObjectAnimation};
use crate::skeleton::{JOINT_COUNT, ROTATED_JOINT_COUNT};

/// The `encoding` value of the header line.
const ENCODING: &str = "jsonl";

#[derive(Serialize, Deserialize)]
struct ObjectHeaderV1<N, F> {
    name: String,
    mesh: MeshRefV1<N, F>,
}

#[derive(Serialize, Deserialize)]
struct HeaderV1<N, F> {
    format: String,
    version: u64,
    encoding: String,
    fps: f32,
    /// Optional when reading, so that a producer that does not know the
    /// length in advance can still stream.
    #[serde(default)]
    frame_count: Option<usize>,
    model_id: String,
    sample_index: u32,
    options: serde_json::Value,
    skeleton: SkeletonV1<N>,
    #[serde(default = "none", skip_serializing_if = "Option::is_none")]
    object: Option<ObjectHeaderV1<N, F>>,
}

fn none<T>() -> Option<T> {
    None
}

#[derive(Serialize, Deserialize)]
struct FrameV1<N> {
    frame: usize,
    joint_positions: N,
    global_rotations: N,
    local_rotations: N,
    root_translation: N,
    contact: [u8; 2],
    #[serde(default = "none", skip_serializing_if = "Option::is_none")]
    object_rotation: Option<N>,
    #[serde(default = "none", skip_serializing_if = "Option::is_none")]
    object_translation: Option<N>,
}

/// Writes `motion` as JSON Lines with the default [`JsonOptions`].
pub fn write_jsonl(motion: &HumanMotion, out: &mut impl Write) -> Result<(), MotionError> {
    write_jsonl_with(motion, &JsonOptions::default(), out)
}

/// Writes `motion` as JSON Lines: a header line, then one line per frame.
pub fn write_jsonl_with(
    motion: &HumanMotion,
    options: &JsonOptions,
    out: &mut impl Write,
) -> Result<(), MotionError> {
    motion.validate()?;
    let mut out = BufWriter::with_capacity(1 << 16, out);
    let header = HeaderV1 {
        format: FORMAT_NAME.to_owned(),
        version: FORMAT_VERSION,
        encoding: ENCODING.to_owned(),
        fps: motion.fps,
        frame_count: Some(motion.frame_count()),
        model_id: motion.metadata.model_id.clone(),
        sample_index: motion.metadata.sample_index,
        options: motion.metadata.options.clone(),
        skeleton: skeleton_block(&motion.skeleton),
        object: motion.object.as_ref().map(|o| ObjectHeaderV1 {
            name: o.name.clone(),
            mesh: mesh_block(o, options),
        }),
    };
    serde_json::to_writer(&mut out, &header).map_err(json_write_error)?;
    let newline = |out: &mut BufWriter<_>| {
        out.write_all(b"\n")
            .map_err(MotionError::io("writing motion jsonl"))
    };
    newline(&mut out)?;
    for i in 0..motion.frame_count() {
        let c = motion.contacts[i];
        let frame = FrameV1 {
            frame: i,
            joint_positions: Flat::Vec3s(&motion.joint_positions[i]),
            global_rotations: Flat::Quats(&motion.global_rotations[i]),
            local_rotations: Flat::Quats(&motion.local_rotations[i]),
            root_translation: Flat::Vec3s(std::slice::from_ref(&motion.root_translation[i])),
            contact: [u8::from(c.left), u8::from(c.right)],
            object_rotation: motion
                .object
                .as_ref()
                .map(|o| Flat::Quats(std::slice::from_ref(&o.rotations[i]))),
            object_translation: motion
                .object
                .as_ref()
                .map(|o| Flat::Vec3s(std::slice::from_ref(&o.translations[i]))),
        };
        serde_json::to_writer(&mut out, &frame).map_err(json_write_error)?;
        newline(&mut out)?;
    }
    out.flush().map_err(MotionError::io("writing motion jsonl"))
}

/// A JSON error at `line_index` (0-based) of the file, with the line number
/// of the whole file rather than of the line.
fn line_error(line_index: usize, e: &serde_json::Error) -> MotionError {
    match json_syntax(e) {
        MotionError::JsonSyntax {
            column, message, ..
        } => MotionError::JsonSyntax {
            line: line_index + 1,
            column,
            message,
        },
        other => other,
    }
}

/// Reads a JSON Lines motion written by [`write_jsonl`]. Blank lines are
/// ignored; frames must come in order.
pub fn read_jsonl(bytes: &[u8]) -> Result<HumanMotion, MotionError> {
    let mut lines = bytes
        .split(|&b| b == b'\n')
        .enumerate()
        .filter(|(_, l)| !l.iter().all(u8::is_ascii_whitespace));
    let Some((header_index, header_line)) = lines.next() else {
        return Err(MotionError::JsonSyntax {
            line: 1,
            column: 1,
            message: "empty motion jsonl, expected a header line".to_owned(),
        });
    };
    let header: HeaderV1<Vec<f32>, Vec<u32>> =
        serde_json::from_slice(header_line).map_err(|e| {
            unsupported_header(header_line).unwrap_or_else(|| line_error(header_index, &e))
        })?;
    check_header(&header.format, header.version)?;
    if header.encoding != ENCODING {
        return Err(field_error(
            "encoding",
            format!("{ENCODING:?}"),
            format!("{:?}", header.encoding),
        ));
    }

    let mut positions = Vec::new();
    let mut globals = Vec::new();
    let mut locals = Vec::new();
    let mut roots = Vec::new();
    let (mut left, mut right) = (Vec::new(), Vec::new());
    let (mut obj_rot, mut obj_trans) = (Vec::new(), Vec::new());
    for (line_index, line) in lines {
        let frame: FrameV1<Vec<f32>> =
            serde_json::from_slice(line).map_err(|e| line_error(line_index, &e))?;
        let i = roots.len();
        let at = |field: &str| format!("line {}: {field}", line_index + 1);
        if frame.frame != i {
            return Err(field_error(
                &at("frame"),
                i.to_string(),
                frame.frame.to_string(),
            ));
        }
        positions.extend(flat(
            &frame.joint_positions,
            3,
            &at("joint_positions"),
            JOINT_COUNT,
            Vec3::from_slice,
        )?);
        globals.extend(flat(
            &frame.global_rotations,
            4,
            &at("global_rotations"),
            ROTATED_JOINT_COUNT,
            Quat::from_slice,
        )?);
        locals.extend(flat(
            &frame.local_rotations,
            4,
            &at("local_rotations"),
            ROTATED_JOINT_COUNT,
            Quat::from_slice,
        )?);
        roots.extend(flat(
            &frame.root_translation,
            3,
            &at("root_translation"),
            1,
            Vec3::from_slice,
        )?);
        left.push(frame.contact[0]);
        right.push(frame.contact[1]);
        if header.object.is_some() {
            let missing = |field: &str| {
                field_error(
                    &at(field),
                    "a value (the header has an object)".to_owned(),
                    "nothing".to_owned(),
                )
            };
            let rot = frame
                .object_rotation
                .ok_or_else(|| missing("object_rotation"))?;
            let trans = frame
                .object_translation
                .ok_or_else(|| missing("object_translation"))?;
            obj_rot.extend(flat(&rot, 4, &at("object_rotation"), 1, Quat::from_slice)?);
            obj_trans.extend(flat(
                &trans,
                3,
                &at("object_translation"),
                1,
                Vec3::from_slice,
            )?);
        }
    }
    let frames = roots.len();
    if let Some(declared) = header.frame_count.filter(|&n| n != frames) {
        return Err(field_error(
            "frame_count",
            format!("{declared} frame lines"),
            format!("{frames}"),
        ));
    }
    let object = match &header.object {
        None => None,
        Some(o) => {
            let mesh: &ReadMesh = &o.mesh;
            let (vertices, faces) = read_object_mesh(mesh)?;
            Some(ObjectAnimation {
                name: o.name.clone(),
                rotations: obj_rot,
                translations: obj_trans,
                vertices,
                faces,
            })
        }
    };
    let motion = HumanMotion {
        fps: header.fps,
        skeleton: read_skeleton(&header.skeleton)?,
        joint_positions: group(positions),
        global_rotations: group(globals),
        local_rotations: group(locals),
        root_translation: roots,
        contacts: read_contacts(&left, &right, frames)?,
        object,
        metadata: MotionMetadata {
            model_id: header.model_id,
            sample_index: header.sample_index,
            options: header.options,
        },
    };
    motion.validate()?;
    Ok(motion)
}
