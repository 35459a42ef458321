//! Malformed and hostile inputs give the specific error a caller can act on
//! (never a panic, never a silently wrong track).

use std::io::Write;

use capture_format::poselog::DropReason;
use capture_format::{
    InputError, InputFiles, ParsedPoseLog, PoseLogError, PoseLogFormat, ZipLimits, parse_pose_log,
};
use zip::write::SimpleFileOptions;

const STRAY_HEADER: &str = "timestamp, frame, x, y, z, qx, qy, qz, qw\n";

fn stray_row(t: f64, frame: usize) -> String {
    format!("{t:.6}, {frame:06}, 0.1, 0.2, 0.3, 0.7071068, 0.0, 0.0, 0.7071068\n")
}

fn stray(rows: usize) -> String {
    let mut text = STRAY_HEADER.to_string();
    for i in 0..rows {
        text += &stray_row(100.0 + i as f64 / 60.0, i);
    }
    text
}

fn zip_of(entries: &[(&str, &[u8])]) -> Vec<u8> {
    let mut writer = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    for (name, bytes) in entries {
        writer.start_file(*name, options).unwrap();
        writer.write_all(bytes).unwrap();
    }
    writer.finish().unwrap().into_inner()
}

fn parse(name: &str, bytes: Vec<u8>) -> Result<ParsedPoseLog, PoseLogError> {
    parse_limited(name, bytes, &ZipLimits::default())
}

fn parse_limited(
    name: &str,
    bytes: Vec<u8>,
    limits: &ZipLimits,
) -> Result<ParsedPoseLog, PoseLogError> {
    let input = InputFiles::from_bytes(name, bytes, limits)?;
    parse_pose_log(&input, None)
}

type Check = fn(&PoseLogError) -> bool;

#[test]
fn malformed_inputs_give_specific_errors() {
    let good_zip = zip_of(&[("scan/odometry.csv", stray(10).as_bytes())]);
    let zeros = vec![b'0'; 4 << 20];
    let symlink_zip = {
        let mut writer = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
        writer
            .add_symlink(
                "scan/odometry.csv",
                "/etc/passwd",
                SimpleFileOptions::default(),
            )
            .unwrap();
        writer.finish().unwrap().into_inner()
    };
    let mut wrong_columns = stray(5);
    wrong_columns += "100.5, 000005, 0.1, 0.2, 0.3, 0.7071068, 0.0, 0.7071068\n";
    wrong_columns += &stray_row(100.6, 6);
    let mut not_a_number = stray(5);
    not_a_number += "100.5, 000005, 0.1, 0.2, 0.3, abc, 0.0, 0.0, 0.7071068\n";
    let mut all_nan = STRAY_HEADER.to_string();
    for i in 0..5 {
        all_nan += &format!("{}, {i}, nan, nan, nan, nan, nan, nan, nan\n", 100 + i);
    }
    let mut backwards = STRAY_HEADER.to_string();
    for i in 0..6 {
        backwards += &stray_row(200.0 - i as f64 / 60.0, i);
    }
    let mut duplicated = STRAY_HEADER.to_string();
    for i in 0..6 {
        duplicated += &stray_row(123.0, i);
    }
    let face_id = format!(
        r#"{{"fps": 60, "poses": [{}]}}"#,
        ["[0,0,0,1,0,0,0]"; 10].join(",")
    );
    let column_major = r#"{"format":"omomo-pose-log","version":1,"kind":"camera","time_unit":"s",
        "frames":[{"timestamp":0,"transform":[1,0,0,0, 0,1,0,0, 0,0,1,0, 1,2,3,1]},
                  {"timestamp":1,"transform":[1,0,0,0, 0,1,0,0, 0,0,1,0, 1,2,3,1]}]}"#;
    let native_v2 = r#"{"format":"omomo-pose-log","version":2,"kind":"camera","frames":[]}"#;
    let native_no_frames = r#"{"format":"omomo-pose-log","version":1,"kind":"camera"}"#;
    let native_bad_kind = r#"{"format":"omomo-pose-log","version":1,"kind":"robot","frames":[]}"#;
    let native_syntax = "{\"format\":\"omomo-pose-log\",\n\"version\":1,,\n}";

    let cases: Vec<(&str, &str, Vec<u8>, Check)> = vec![
        (
            "truncated zip",
            "upload.zip",
            good_zip[..good_zip.len() - 30].to_vec(),
            |e| matches!(e, PoseLogError::Input(InputError::TruncatedZip { .. })),
        ),
        (
            "zip bomb",
            "bomb.zip",
            zip_of(&[("odometry.csv", &zeros)]),
            |e| matches!(e, PoseLogError::Input(InputError::CompressionRatio { ratio, .. }) if *ratio > 200),
        ),
        (
            "path traversal",
            "evil.zip",
            zip_of(&[("../../etc/odometry.csv", b"x")]),
            |e| matches!(e, PoseLogError::Input(InputError::UnsafePath { entry }) if entry.contains("..")),
        ),
        (
            "absolute path",
            "evil.zip",
            zip_of(&[("/tmp/odometry.csv", b"x")]),
            |e| matches!(e, PoseLogError::Input(InputError::UnsafePath { .. })),
        ),
        (
            "drive letter",
            "evil.zip",
            zip_of(&[("C:\\odometry.csv", b"x")]),
            |e| matches!(e, PoseLogError::Input(InputError::UnsafePath { .. })),
        ),
        ("symlink", "link.zip", symlink_zip, |e| {
            matches!(e, PoseLogError::Input(InputError::Symlink { .. }))
        }),
        (
            "wrong column count",
            "odometry.csv",
            wrong_columns.into_bytes(),
            |e| {
                matches!(
                    e,
                    PoseLogError::WrongColumns {
                        line: 7,
                        found: 8,
                        ..
                    }
                )
            },
        ),
        (
            "text in numeric field",
            "odometry.csv",
            not_a_number.into_bytes(),
            |e| matches!(e, PoseLogError::NotANumber { line: 7, column, text, .. } if column == "qx" && text == "abc"),
        ),
        (
            "zero frames",
            "odometry.csv",
            STRAY_HEADER.as_bytes().to_vec(),
            |e| matches!(e, PoseLogError::NoFrames { .. }),
        ),
        ("one frame", "odometry.csv", stray(1).into_bytes(), |e| {
            matches!(
                e,
                PoseLogError::TooFewFrames {
                    found: 1,
                    need: 2,
                    ..
                }
            )
        }),
        (
            "all NaN",
            "odometry.csv",
            all_nan.into_bytes(),
            |e| matches!(e, PoseLogError::AllFramesInvalid { reason, .. } if reason.contains("NaN")),
        ),
        (
            "timestamps going backwards",
            "odometry.csv",
            backwards.into_bytes(),
            |e| matches!(e, PoseLogError::TimeNotIncreasing { backwards: 5, .. }),
        ),
        (
            "timestamps all duplicated",
            "odometry.csv",
            duplicated.into_bytes(),
            |e| matches!(e, PoseLogError::TimeNotIncreasing { duplicates: 5, .. }),
        ),
        (
            "unknown format",
            "notes.txt",
            b"hello, world\n1, 2\n3, 4\n".to_vec(),
            |e| matches!(e, PoseLogError::UnknownFormat { files } if files == &["notes.txt"]),
        ),
        (
            "empty file",
            "odometry.csv",
            Vec::new(),
            |e| matches!(e, PoseLogError::EmptyFile { file } if file == "odometry.csv"),
        ),
        (
            "whitespace only",
            "odometry.csv",
            b"\r\n  \n".to_vec(),
            |e| matches!(e, PoseLogError::EmptyFile { .. }),
        ),
        (
            "FaceID record3d",
            "metadata.json",
            face_id.into_bytes(),
            |e| matches!(e, PoseLogError::AllFramesInvalid { reason, .. } if reason.contains("FaceID")),
        ),
        (
            "column-major native transform",
            "log.json",
            column_major.as_bytes().to_vec(),
            |e| matches!(e, PoseLogError::BadRotation { detail, .. } if detail.contains("column-major")),
        ),
        (
            "unsupported native version",
            "log.json",
            native_v2.as_bytes().to_vec(),
            |e| matches!(e, PoseLogError::Schema { message, .. } if message.contains("version 2")),
        ),
        (
            "native without frames",
            "log.json",
            native_no_frames.as_bytes().to_vec(),
            |e| matches!(e, PoseLogError::MissingField { field, .. } if field == "frames"),
        ),
        (
            "native unknown kind",
            "log.json",
            native_bad_kind.as_bytes().to_vec(),
            |e| matches!(e, PoseLogError::Schema { message, .. } if message.contains("robot")),
        ),
        (
            "native JSON syntax",
            "log.json",
            native_syntax.as_bytes().to_vec(),
            |e| matches!(e, PoseLogError::Syntax { line: 2, .. }),
        ),
        (
            "not UTF-8",
            "odometry.csv",
            [STRAY_HEADER.as_bytes(), b"\xff\xfe1,2\n"].concat(),
            |e| matches!(e, PoseLogError::Syntax { line: 2, .. }),
        ),
    ];
    for (case, name, bytes, check) in cases {
        match parse(name, bytes) {
            Ok(parsed) => panic!(
                "{case}: parsed {} frames, expected an error",
                parsed.frames_kept
            ),
            Err(e) => {
                assert!(check(&e), "{case}: wrong error: {e:?}");
                let message = e.to_string();
                assert!(!message.ends_with('.'), "{case}: {message}");
                assert!(
                    message.chars().next().is_some_and(|c| !c.is_uppercase()),
                    "{case}: {message}"
                );
            }
        }
    }
}

#[test]
fn forced_format_reports_what_it_found() {
    let bytes = "t,fx\n1,2\n";
    let input = InputFiles::from_files(vec![
        capture_format::InputFile {
            path: "a.csv".into(),
            bytes: bytes.into(),
        },
        capture_format::InputFile {
            path: "b.csv".into(),
            bytes: bytes.into(),
        },
    ]);
    let err = parse_pose_log(&input, Some(PoseLogFormat::IosLogger)).unwrap_err();
    assert!(
        matches!(
            err,
            PoseLogError::FormatNotFound {
                format: "ios-logger",
                ..
            }
        ),
        "{err}"
    );
    // Forcing a format on a single file reports that format's own errors.
    let one = InputFiles::from_bytes("x.txt", b"1,2,3\n".to_vec(), &ZipLimits::default()).unwrap();
    let err = parse_pose_log(&one, Some(PoseLogFormat::IosLogger)).unwrap_err();
    assert!(
        matches!(
            err,
            PoseLogError::WrongColumns {
                line: 1,
                found: 3,
                ..
            }
        ),
        "{err}"
    );
    // Invalid UTF-8 in the forced file is a syntax error with its line.
    let bad =
        InputFiles::from_bytes("x.txt", b"1,2\n\xff".to_vec(), &ZipLimits::default()).unwrap();
    let err = parse_pose_log(&bad, Some(PoseLogFormat::IosLogger)).unwrap_err();
    assert!(matches!(err, PoseLogError::Syntax { line: 2, .. }), "{err}");
}

#[test]
fn zip_limits_are_enforced() {
    let many: Vec<(String, Vec<u8>)> = (0..5)
        .map(|i| (format!("f{i}.csv"), b"1".to_vec()))
        .collect();
    let refs: Vec<(&str, &[u8])> = many
        .iter()
        .map(|(n, b)| (n.as_str(), b.as_slice()))
        .collect();
    let limits = ZipLimits {
        max_entries: 4,
        ..ZipLimits::default()
    };
    let err = InputFiles::from_bytes("many.zip", zip_of(&refs), &limits).unwrap_err();
    assert!(
        matches!(
            err,
            InputError::TooManyEntries {
                found: 5,
                max: 4,
                ..
            }
        ),
        "{err}"
    );

    let big = stray(200);
    let limits = ZipLimits {
        max_entry_bytes: 1000,
        ..ZipLimits::default()
    };
    let err = InputFiles::from_bytes(
        "big.zip",
        zip_of(&[("odometry.csv", big.as_bytes())]),
        &limits,
    )
    .unwrap_err();
    assert!(
        matches!(err, InputError::EntryTooLarge { max: 1000, .. }),
        "{err}"
    );
    let limits = ZipLimits {
        max_total_bytes: 1000,
        ..ZipLimits::default()
    };
    let two = zip_of(&[
        ("a/odometry.csv", &big.as_bytes()[..600]),
        ("b/odometry.csv", &big.as_bytes()[..600]),
    ]);
    let err = InputFiles::from_bytes("two.zip", two, &limits).unwrap_err();
    assert!(
        matches!(err, InputError::TotalTooLarge { max: 1000, .. }),
        "{err}"
    );
}

/// A header that understates the inflated size cannot make the reader hold
/// more than the limit: the capped reader stops one byte past it.
#[test]
fn lying_size_headers_are_caught_while_inflating() {
    let payload = vec![b'1'; 300_000];
    let mut bytes = zip_of(&[("odometry.csv", &payload)]);
    let patch = |bytes: &mut Vec<u8>, signature: &[u8; 4], offset: usize| {
        let at = bytes.windows(4).position(|w| w == signature).unwrap();
        bytes[at + offset..at + offset + 4].copy_from_slice(&100u32.to_le_bytes());
    };
    patch(&mut bytes, b"PK\x03\x04", 22); // local header: uncompressed size
    patch(&mut bytes, b"PK\x01\x02", 24); // central directory: uncompressed size
    let limits = ZipLimits {
        max_entry_bytes: 10_000,
        ..ZipLimits::default()
    };
    let err = InputFiles::from_bytes("liar.zip", bytes, &limits).unwrap_err();
    assert!(
        matches!(
            err,
            InputError::EntryTooLarge {
                size: 10_001,
                max: 10_000,
                ..
            }
        ),
        "{err:?}"
    );
}

/// Media entries are counted but never inflated, so even a bomb among them
/// costs nothing.
#[test]
fn media_entries_are_skipped_unread() {
    let zeros = vec![0u8; 8 << 20];
    let bytes = zip_of(&[
        ("rgbd/0.jpg", &zeros),
        ("rgbd/0.depth", b"x"),
        ("rgb.mp4", b"x"),
        (
            "metadata",
            br#"{"fps": 60, "poses": [[0,0,0,1,0,0,0],[0,0,0.0998,0.995,0.1,0,0]]}"#,
        ),
    ]);
    let input = InputFiles::from_bytes("capture.r3d", bytes, &ZipLimits::default()).unwrap();
    assert_eq!(input.paths(), ["metadata"]);
    assert_eq!(input.skipped, ["rgb.mp4", "rgbd/0.depth", "rgbd/0.jpg"]);
    let parsed = parse_pose_log(&input, None).unwrap();
    assert_eq!(parsed.format, PoseLogFormat::Record3d);
    assert_eq!(parsed.frames_kept, 2);
}

#[test]
fn partially_bad_rows_are_dropped_and_reported() {
    // ARKit-Data-Logger rows: a slightly non-orthonormal rotation (float
    // noise, repaired), a scaled one (rejected), an identity (tracking loss).
    let row = |t: u64, s: f64| format!("{t} {s} 0 0 0.1 0 {s} 0 0.2 0 0 {s} 0.3 \n");
    let mut text = "# Created at 2024\n".to_string();
    let mut t = 1_000_000_000_000u64;
    for i in 0..20 {
        let scale = match i {
            5 => 1.002,
            9 => 1.2,
            _ => 0.0,
        };
        text += &if i == 12 {
            format!("{t} 1 0 0 0 0 1 0 0 0 0 1 0 \n")
        } else if scale > 0.0 {
            row(t, scale)
        } else {
            // A rotation of 90° about z.
            format!("{t} 0 -1 0 0.1 1 0 0 0.2 0 0 1 0.3 \n")
        };
        t += 16_666_667;
    }
    let parsed = parse("ARKit_camera_pose.txt", text.into_bytes()).unwrap();
    assert_eq!(parsed.format, PoseLogFormat::ArkitDataLogger);
    assert_eq!(parsed.rows_read, 20);
    assert_eq!(parsed.frames_kept, 18);
    let reasons: Vec<_> = parsed
        .dropped
        .iter()
        .map(|d| (d.reason, d.count, d.first_row))
        .collect();
    assert_eq!(
        reasons,
        [
            (DropReason::NonOrthonormal, 1, 11),
            (DropReason::IdentityPose, 1, 14)
        ]
    );
    assert_eq!(parsed.tracking_loss.len(), 1);
    // Both drops leave a hole: three segments.
    assert_eq!(parsed.segments.len(), 3);
    // The repaired row is an exact rotation (identity, from 1.002 I).
    let repaired = parsed.track.frames[5].pose.rotation;
    assert!(repaired.is_normalized() && repaired.xyz().length() < 1e-9);
}

/// A Stray row with a real, changing pose.
fn moving_row(t: f64, frame: usize) -> String {
    let a = frame as f64 * 0.01;
    format!(
        "{t:.6}, {frame:06}, {:.6}, 0.2, 0.3, {:.7}, 0.0, 0.0, {:.7}\n",
        0.1 + a,
        (a / 2.0).sin(),
        (a / 2.0).cos()
    )
}

#[test]
fn captures_that_cannot_be_motion_are_refused_with_what_to_do() {
    // 1. Tracking never initialised: every row is the identity.
    let mut identity = STRAY_HEADER.to_string();
    for i in 0..30 {
        identity += &format!(
            "{:.6}, {i:06}, 0, 0, 0, 0, 0, 0, 1\n",
            100.0 + i as f64 / 60.0
        );
    }
    let err = parse("odometry.csv", identity.into_bytes()).unwrap_err();
    assert!(
        matches!(
            err,
            PoseLogError::TrackingNeverInitialised {
                rows: 30,
                identity_rows: 30,
                ..
            }
        ),
        "{err:?}"
    );
    let message = err.to_string();
    assert!(message.contains("tracking never initialised"), "{message}");
    assert!(message.contains("record again"), "{message}");

    // 2a. Two clocks interleaved: every other row jumps back 400 s.
    let mut interleaved = STRAY_HEADER.to_string();
    for i in 0..40 {
        let t = if i % 2 == 0 { 100.0 } else { 500.0 } + i as f64 / 60.0;
        interleaved += &moving_row(t, i);
    }
    let err = parse("odometry.csv", interleaved.into_bytes()).unwrap_err();
    // Header on line 1, row 0 on line 2: the first step back is row 2, line 4.
    assert!(
        matches!(
            err,
            PoseLogError::TimeRunsBackwards {
                row: 4,
                count: 19,
                steps: 39,
                ..
            }
        ),
        "{err:?}"
    );
    let message = err.to_string();
    assert!(message.contains("split it"), "{message}");
    assert!(message.contains("by 399.983 s"), "{message}");

    // 2b. A second recording appended, starting earlier: one big step back.
    let mut appended = STRAY_HEADER.to_string();
    for i in 0..200 {
        let t = if i < 100 { 200.0 } else { 150.0 } + (i % 100) as f64 / 60.0;
        appended += &moving_row(t, i);
    }
    let err = parse("odometry.csv", appended.into_bytes()).unwrap_err();
    assert!(
        matches!(err, PoseLogError::TimeRunsBackwards { row: 102, count: 1, largest_back_s, .. } if largest_back_s > 51.0),
        "{err:?}"
    );

    // 3. A rotation block scaled by 1.5 is still ARKit-Data-Logger.
    let mut scaled = "# Created at 2024\n".to_string();
    for i in 0..20u64 {
        let t = 1_000_000_000_000 + i * 16_666_667;
        scaled += &format!("{t} 0 -1.5 0 0.1 1.5 0 0 0.2 0 0 1.5 0.3 \n");
    }
    let input = InputFiles::from_bytes(
        "ARKit_camera_pose.txt",
        scaled.clone().into_bytes(),
        &ZipLimits::default(),
    )
    .unwrap();
    assert_eq!(
        capture_format::poselog::detect_format(&input).unwrap().0,
        PoseLogFormat::ArkitDataLogger
    );
    let err = parse("ARKit_camera_pose.txt", scaled.into_bytes()).unwrap_err();
    assert!(
        matches!(
            err,
            PoseLogError::NotOrthonormal {
                row: 2,
                count: 20,
                rows: 20,
                ..
            }
        ),
        "{err:?}"
    );
    let message = err.to_string();
    assert!(
        message.contains("rotation not orthonormal at row 2"),
        "{message}"
    );
    assert!(message.contains("1.500 long"), "{message}");

    // 4. Two poses ten minutes apart: a gap, never 18k interpolated frames.
    let two = format!(
        "{STRAY_HEADER}{}{}",
        moving_row(100.0, 0),
        moving_row(699.0, 1)
    );
    let err = parse("odometry.csv", two.into_bytes()).unwrap_err();
    assert!(
        matches!(err, PoseLogError::NoSegment { frames: 2, row: 3, longest_gap_s, .. } if (longest_gap_s - 599.0).abs() < 1e-6),
        "{err:?}"
    );
    assert!(err.to_string().contains("599.0 s"), "{err}");

    for message in [message, err.to_string()] {
        assert!(!message.ends_with('.'), "{message}");
    }
}

#[test]
fn near_misses_of_the_refusals_still_parse() {
    // Identity rows before tracking starts are dropped and counted.
    let mut late_start = STRAY_HEADER.to_string();
    for i in 0..30 {
        let t = 100.0 + i as f64 / 60.0;
        late_start += &if i < 5 {
            format!("{t:.6}, {i:06}, 0, 0, 0, 0, 0, 0, 1\n")
        } else {
            moving_row(t, i)
        };
    }
    let parsed = parse("odometry.csv", late_start.into_bytes()).unwrap();
    assert_eq!(parsed.frames_kept, 25);
    assert!(
        parsed
            .dropped
            .iter()
            .any(|d| d.reason == DropReason::IdentityPose && d.count == 5 && d.first_row == 2)
    );

    // One swapped pair of rows is sorted into place.
    let mut swapped = STRAY_HEADER.to_string();
    for i in 0..30 {
        let k = match i {
            10 => 11,
            11 => 10,
            _ => i,
        };
        swapped += &moving_row(100.0 + k as f64 / 60.0, i);
    }
    let parsed = parse("odometry.csv", swapped.into_bytes()).unwrap();
    assert_eq!(parsed.frames_kept, 30);
    assert!(
        parsed
            .warnings
            .iter()
            .any(|w| w.contains("sorted into place"))
    );

    // A long pause between two stretches is a gap, not interpolated.
    let mut paused = STRAY_HEADER.to_string();
    for i in 0..20 {
        let t = 100.0 + i as f64 / 60.0 + if i >= 10 { 30.0 } else { 0.0 };
        paused += &moving_row(t, i);
    }
    let parsed = parse("odometry.csv", paused.into_bytes()).unwrap();
    assert_eq!(parsed.segments, vec![0..10, 10..20]);
    assert_eq!(parsed.gaps.len(), 1);
}
