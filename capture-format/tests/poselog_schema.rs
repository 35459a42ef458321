//! The published JSON Schema of the native pose log and the parser agree:
//! the same required keys, the same enum values, and the committed native
//! fixtures have the documented shape.

use capture_format::poselog::native::{REQUIRED_FRAME_KEYS, REQUIRED_KEYS};
use capture_format::{InputFiles, PoseLogError, ZipLimits, parse_pose_log};
use serde_json::{Value, json};

const SCHEMA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/schemas/native-pose-log.schema.json"
);
const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/poselog");

fn schema() -> Value {
    serde_json::from_slice(&std::fs::read(SCHEMA).unwrap()).unwrap()
}

fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect()
}

fn parse(doc: &Value) -> Result<capture_format::ParsedPoseLog, PoseLogError> {
    let input = InputFiles::from_bytes(
        "log.json",
        doc.to_string().into_bytes(),
        &ZipLimits::default(),
    )?;
    parse_pose_log(&input, None)
}

fn minimal() -> Value {
    json!({
        "format": "omomo-pose-log", "version": 1, "kind": "camera", "time_unit": "s",
        "frames": [
            {"timestamp": 0.0, "position": [0, 0, 0.1], "orientation": [0, 0, 0, 1]},
            {"timestamp": 0.5, "transform": [1,0,0,0, 0,1,0,0, 0,0,1,0.2, 0,0,0,1]}
        ]
    })
}

#[test]
fn required_keys_match_the_parser() {
    let schema = schema();
    assert_eq!(strings(&schema["required"]), REQUIRED_KEYS);
    assert_eq!(
        strings(&schema["$defs"]["frame"]["required"]),
        REQUIRED_FRAME_KEYS
    );
    assert!(parse(&minimal()).is_ok());
    for key in REQUIRED_KEYS {
        let mut doc = minimal();
        doc.as_object_mut().unwrap().remove(key);
        let err = parse(&doc).unwrap_err();
        // Without `format` the document is no longer recognisable as ours.
        let named = match &err {
            PoseLogError::MissingField { field, .. } => field == key,
            PoseLogError::UnknownFormat { .. } => key == "format",
            _ => false,
        };
        assert!(named, "removing {key}: {err:?}");
    }
    for key in REQUIRED_FRAME_KEYS {
        let mut doc = minimal();
        doc["frames"][1].as_object_mut().unwrap().remove(key);
        let err = parse(&doc).unwrap_err();
        assert!(
            matches!(&err, PoseLogError::MissingField { field, .. } if field == &format!("frames[1].{key}")),
            "{err:?}"
        );
    }
    // Neither a transform nor position + orientation.
    let mut doc = minimal();
    doc["frames"][0]
        .as_object_mut()
        .unwrap()
        .remove("orientation");
    assert!(matches!(
        parse(&doc),
        Err(PoseLogError::MissingField { .. })
    ));
}

#[test]
fn enum_values_match_the_parser() {
    let schema = schema();
    let props = &schema["properties"];
    let cases = [
        ("kind", strings(&props["kind"]["enum"])),
        ("time_unit", strings(&props["time_unit"]["enum"])),
        ("camera_axes", strings(&props["camera_axes"]["enum"])),
        ("world", strings(&props["world"]["enum"])),
    ];
    for (key, values) in cases {
        for value in &values {
            let mut doc = minimal();
            doc[key] = json!(value);
            if key == "time_unit" {
                // Keep the intervals plausible in every unit.
                let scale = match value.as_str() {
                    "s" => 1.0,
                    "ms" => 1e3,
                    "us" => 1e6,
                    _ => 1e9,
                };
                doc["frames"][1]["timestamp"] = json!(0.5 * scale);
            }
            if key == "kind" && value == "object" {
                doc.as_object_mut().unwrap().remove("camera_axes");
            }
            assert!(parse(&doc).is_ok(), "{key} = {value}");
        }
        let mut doc = minimal();
        doc[key] = json!("bogus");
        assert!(
            matches!(parse(&doc), Err(PoseLogError::Schema { .. })),
            "{key} = bogus"
        );
    }
    let states = strings(&schema["$defs"]["frame"]["properties"]["tracking_state"]["enum"]);
    for state in &states {
        let mut doc = minimal();
        doc["frames"][0]["tracking_state"] = json!(state);
        doc["frames"].as_array_mut().unwrap().push(json!(
            {"timestamp": 1.0, "position": [0, 0, 0.3], "orientation": [0, 0, 0, 1]}));
        let parsed = parse(&doc).unwrap();
        assert_eq!(
            parsed.frames_kept,
            if state == "normal" { 3 } else { 2 },
            "{state}"
        );
    }
}

/// The committed native fixtures use only documented keys and satisfy the
/// schema's required lists and the transform / position + orientation rule.
#[test]
fn fixtures_have_the_documented_shape() {
    let schema = schema();
    let top_keys: Vec<&String> = schema["properties"].as_object().unwrap().keys().collect();
    let frame_keys: Vec<&String> = schema["$defs"]["frame"]["properties"]
        .as_object()
        .unwrap()
        .keys()
        .collect();
    let check_frame = |frame: &Value| {
        let obj = frame.as_object().unwrap();
        assert!(obj.keys().all(|k| frame_keys.contains(&k)), "{obj:?}");
        assert!(REQUIRED_FRAME_KEYS.iter().all(|k| obj.contains_key(*k)));
        let matrix = obj.contains_key("transform");
        let quat = obj.contains_key("position") && obj.contains_key("orientation");
        assert!(matrix != quat, "{obj:?}");
        if let Some(m) = obj.get("transform") {
            assert_eq!(m.as_array().unwrap().len(), 16);
        }
    };
    let doc: Value = serde_json::from_slice(
        &std::fs::read(format!("{FIXTURES}/native_camera/export/capture.json")).unwrap(),
    )
    .unwrap();
    let obj = doc.as_object().unwrap();
    assert!(obj.keys().all(|k| top_keys.contains(&k)));
    assert!(REQUIRED_KEYS.iter().all(|k| obj.contains_key(*k)));
    doc["frames"]
        .as_array()
        .unwrap()
        .iter()
        .for_each(check_frame);

    let text = std::fs::read_to_string(format!(
        "{FIXTURES}/native_object_jsonl/export/object_track.jsonl"
    ))
    .unwrap();
    let mut lines = text.lines();
    let header: Value = serde_json::from_str(lines.next().unwrap()).unwrap();
    let header = header.as_object().unwrap();
    assert!(header.keys().all(|k| top_keys.contains(&k)));
    assert!(
        REQUIRED_KEYS
            .iter()
            .filter(|k| **k != "frames")
            .all(|k| header.contains_key(*k))
    );
    for line in lines {
        check_frame(&serde_json::from_str(line).unwrap());
    }
}
