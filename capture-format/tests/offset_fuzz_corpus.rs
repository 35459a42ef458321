//! Replays the committed seed corpus of the `rig_offset` fuzz target:
//! `ok_*` seeds must parse to a rigid transform, `bad_*` seeds must fail.

use std::path::Path;

use capture_format::offset::parse_rig_offset;

#[test]
fn rig_offset_corpus_replays() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/rig_offset");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.unwrap().path();
        let file = path.file_name().unwrap().to_string_lossy().into_owned();
        if file.starts_with('.') {
            continue;
        }
        let result = parse_rig_offset(&std::fs::read(&path).unwrap());
        if file.starts_with("ok_") {
            let offset = result.unwrap_or_else(|e| panic!("{file}: {e}"));
            assert!(
                (offset.obj_from_cam.rotation.length() - 1.0).abs() < 1e-12,
                "{file}"
            );
        } else if file.starts_with("bad_") {
            assert!(result.is_err(), "{file} parsed but is a bad_ seed");
        }
        seen += 1;
    }
    assert!(seen >= 3, "only {seen} seeds in {}", dir.display());
}
