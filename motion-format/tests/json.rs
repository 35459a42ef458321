//! The motion JSON and JSON Lines files: round trips, byte identity, the
//! schema file, and errors on bad input.

mod common;

use motion_format::json::{JsonOptions, write_json_with};
use motion_format::{MotionError, read_json, read_jsonl, write_json, write_jsonl};

#[test]
fn json_roundtrip_is_lossless_and_byte_identical() {
    let motion = common::walk(90);
    let mut first = Vec::new();
    write_json(&motion, &mut first).unwrap();
    let back = read_json(&first).unwrap();
    assert_eq!(back.frame_count(), 90);
    assert_eq!(back.fps, 30.0);
    assert_eq!(back.metadata, motion.metadata);
    assert_eq!(back.contacts, motion.contacts);
    for (a, b) in back
        .joint_positions
        .iter()
        .flatten()
        .zip(motion.joint_positions.iter().flatten())
    {
        assert!((*a - *b).abs().max_element() <= 0.5e-4 + 1e-6);
    }
    for (a, b) in back
        .local_rotations
        .iter()
        .flatten()
        .zip(motion.local_rotations.iter().flatten())
    {
        assert!(
            (glam::Vec4::from(*a) - glam::Vec4::from(*b))
                .abs()
                .max_element()
                <= 0.5e-5 + 1e-7
        );
    }
    let object = back.object.as_ref().unwrap();
    let original = motion.object.as_ref().unwrap();
    assert_eq!(object.faces, original.faces);
    assert_eq!(object.vertices.len(), original.vertices.len());
    let mut second = Vec::new();
    write_json(&back, &mut second).unwrap();
    assert!(first == second, "second write differs");
}

#[test]
fn jsonl_roundtrip_is_byte_identical_and_agrees_with_json() {
    let motion = common::walk(45);
    let mut lines = Vec::new();
    write_jsonl(&motion, &mut lines).unwrap();
    assert_eq!(lines.iter().filter(|&&b| b == b'\n').count(), 46);
    let back = read_jsonl(&lines).unwrap();
    let mut again = Vec::new();
    write_jsonl(&back, &mut again).unwrap();
    assert!(lines == again);
    // Both encodings round to the same values.
    let mut via_json = Vec::new();
    write_json(&motion, &mut via_json).unwrap();
    assert_eq!(read_json(&via_json).unwrap(), back);
}

#[test]
fn mesh_reference_without_geometry() {
    let motion = common::walk(10);
    let options = JsonOptions {
        object_mesh_uri: Some("https://example.invalid/box.obj".into()),
        omit_object_mesh: true,
    };
    let mut out = Vec::new();
    write_json_with(&motion, &options, &mut out).unwrap();
    let doc: serde_json::Value = serde_json::from_slice(&out).unwrap();
    let mesh = &doc["object"]["mesh"];
    assert_eq!(
        mesh["vertex_count"],
        motion.object.as_ref().unwrap().vertices.len()
    );
    assert_eq!(mesh["uri"], "https://example.invalid/box.obj");
    assert!(mesh.get("vertices").is_none());
    let back = read_json(&out).unwrap();
    assert!(back.object.unwrap().vertices.is_empty());
}

#[test]
fn written_document_has_every_key_the_schema_requires() {
    let schema: serde_json::Value =
        serde_json::from_str(include_str!("../../schemas/motion.schema.json")).unwrap();
    let mut out = Vec::new();
    write_json(&common::walk(3), &mut out).unwrap();
    let doc: serde_json::Value = serde_json::from_slice(&out).unwrap();
    fn check(schema: &serde_json::Value, doc: &serde_json::Value, path: &str) {
        if let Some(required) = schema["required"].as_array() {
            for key in required {
                let key = key.as_str().unwrap();
                assert!(doc.get(key).is_some(), "{path}.{key} missing");
                check(
                    &schema["properties"][key],
                    &doc[key],
                    &format!("{path}.{key}"),
                );
            }
        }
        if let Some(c) = schema.get("const") {
            assert_eq!(doc, c, "{path}");
        }
    }
    check(&schema, &doc, "$");
    // And nothing the schema does not know at the top level.
    for key in doc.as_object().unwrap().keys() {
        assert!(
            schema["properties"].get(key).is_some(),
            "{key} not in the schema"
        );
    }
}

#[test]
fn bad_documents_are_errors_with_context() {
    let mut out = Vec::new();
    write_json(&common::walk(4), &mut out).unwrap();
    let text = String::from_utf8(out).unwrap();

    let other = text.replacen("\"version\":1", "\"version\":7", 1);
    assert!(matches!(
        read_json(other.as_bytes()),
        Err(MotionError::JsonUnsupported { version: 7, .. })
    ));
    let err = read_json(&text.as_bytes()[..text.len() / 2]).unwrap_err();
    assert!(
        matches!(err, MotionError::JsonSyntax { line: 1, .. }),
        "{err}"
    );
    let short = text.replacen("\"frame_count\":4", "\"frame_count\":5", 1);
    let err = read_json(short.as_bytes()).unwrap_err();
    assert!(
        matches!(&err, MotionError::JsonField { field, .. } if field == "channels.joint_positions"),
        "{err}"
    );
    let renamed = text.replacen("\"left_knee\"", "\"knee\"", 1);
    assert!(matches!(
        read_json(renamed.as_bytes()),
        Err(MotionError::JsonField { .. })
    ));
    assert!(read_json(b"").is_err());
    assert!(read_jsonl(b"\n\n").is_err());
}

#[test]
fn jsonl_frame_errors_name_the_line() {
    let mut out = Vec::new();
    write_jsonl(&common::walk(3), &mut out).unwrap();
    let text = String::from_utf8(out).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[2] = "{\"frame\":1,\"joint_positions\":[1]}";
    let err = read_jsonl(lines.join("\n").as_bytes()).unwrap_err();
    assert!(
        matches!(err, MotionError::JsonSyntax { line: 3, .. }),
        "{err}"
    );
    let dropped: Vec<&str> = text.lines().take(3).collect();
    let err = read_jsonl(dropped.join("\n").as_bytes()).unwrap_err();
    assert!(
        matches!(&err, MotionError::JsonField { field, .. } if field == "frame_count"),
        "{err}"
    );
}
