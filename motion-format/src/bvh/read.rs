//! The BVH reader: a tokenizer with line numbers and a recursive-descent
//! parser for the hierarchy, then the frame values chunked by channel count.

use glam::Vec3;

use super::{BvhChannel, BvhClip, BvhJoint, BvhWarning};
use crate::error::MotionError;

/// Nesting deeper than this is rejected, so hostile input cannot overflow the
/// stack (real skeletons are at most a few dozen levels deep).
const MAX_DEPTH: usize = 256;

/// A hierarchy without channels has no frame data to bound its `Frames:`
/// count; this is the most we accept (over 9 hours at 30 fps).
const MAX_EMPTY_FRAMES: usize = 1_000_000;

struct Tokens<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Tokens<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Self {
            bytes,
            pos: 0,
            line: 1,
        }
    }

    /// The next token and its 1-based line; `{` and `}` are tokens of their
    /// own even when glued to a word.
    fn next(&mut self) -> Option<(&'a str, usize)> {
        while let Some(&b) = self.bytes.get(self.pos) {
            if b == b'\n' {
                self.line += 1;
            }
            if !b.is_ascii_whitespace() {
                break;
            }
            self.pos += 1;
        }
        let start = self.pos;
        let first = *self.bytes.get(start)?;
        self.pos += 1;
        if first != b'{' && first != b'}' {
            while let Some(&b) = self.bytes.get(self.pos) {
                if b.is_ascii_whitespace() || b == b'{' || b == b'}' {
                    break;
                }
                self.pos += 1;
            }
        }
        // Non-UTF-8 names are replaced by an empty token, which the grammar
        // then rejects with the line number.
        let text = std::str::from_utf8(&self.bytes[start..self.pos]).unwrap_or("");
        Some((text, self.line))
    }

    fn keyword(&mut self, what: &str) -> Result<usize, MotionError> {
        match self.next() {
            Some((t, line)) if t.eq_ignore_ascii_case(what) => Ok(line),
            other => Err(unexpected(other, &format!("{what:?}"), self.line)),
        }
    }

    fn word(&mut self, expected: &str) -> Result<(&'a str, usize), MotionError> {
        match self.next() {
            Some((t, line)) if !t.is_empty() && t != "{" && t != "}" => Ok((t, line)),
            other => Err(unexpected(other, expected, self.line)),
        }
    }

    fn number(&mut self, expected: &str) -> Result<f32, MotionError> {
        let (t, line) = self.word(expected)?;
        parse_number(t, line, expected)
    }
}

fn parse_number(t: &str, line: usize, expected: &str) -> Result<f32, MotionError> {
    match t.parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(MotionError::BvhSyntax {
            line,
            expected: expected.to_owned(),
            found: t.to_owned(),
        }),
    }
}

fn unexpected(found: Option<(&str, usize)>, expected: &str, eof_line: usize) -> MotionError {
    let (found, line) = found.map_or((String::new(), eof_line), |(t, l)| (t.to_owned(), l));
    MotionError::BvhSyntax {
        line,
        expected: expected.to_owned(),
        found,
    }
}

struct Parser<'a> {
    tokens: Tokens<'a>,
    joints: Vec<BvhJoint>,
    channel_count: usize,
}

impl Parser<'_> {
    /// Parses `{ OFFSET … CHANNELS … children }` for the joint just named.
    fn joint_body(
        &mut self,
        name: String,
        parent: Option<usize>,
        depth: usize,
    ) -> Result<(), MotionError> {
        if depth > MAX_DEPTH {
            return Err(MotionError::BvhSyntax {
                line: self.tokens.line,
                expected: format!("at most {MAX_DEPTH} nested joints"),
                found: name,
            });
        }
        self.tokens.keyword("{")?;
        self.tokens.keyword("OFFSET")?;
        let offset = self.offset()?;
        self.tokens.keyword("CHANNELS")?;
        let (count_token, line) = self.tokens.word("a channel count")?;
        let count: usize = count_token.parse().map_err(|_| MotionError::BvhSyntax {
            line,
            expected: "a channel count".to_owned(),
            found: count_token.to_owned(),
        })?;
        if count > 6 {
            return Err(MotionError::BvhSyntax {
                line,
                expected: "at most 6 channels".to_owned(),
                found: count_token.to_owned(),
            });
        }
        let mut channels = Vec::with_capacity(count);
        for _ in 0..count {
            let (t, line) = self.tokens.word("a channel name")?;
            channels.push(
                BvhChannel::from_name(t).ok_or_else(|| MotionError::BvhSyntax {
                    line,
                    expected: "a channel name (Xposition … Zrotation)".to_owned(),
                    found: t.to_owned(),
                })?,
            );
        }
        let index = self.joints.len();
        self.joints.push(BvhJoint {
            name,
            parent,
            offset,
            channels,
            first_channel: self.channel_count,
            is_end_site: false,
        });
        self.channel_count += count;
        loop {
            match self.tokens.next() {
                Some(("}", _)) => return Ok(()),
                Some((t, _)) if t.eq_ignore_ascii_case("JOINT") => {
                    let (child, _) = self.tokens.word("a joint name")?;
                    self.joint_body(child.to_owned(), Some(index), depth + 1)?;
                }
                Some((t, _)) if t.eq_ignore_ascii_case("End") => {
                    self.tokens.keyword("Site")?;
                    self.tokens.keyword("{")?;
                    self.tokens.keyword("OFFSET")?;
                    let offset = self.offset()?;
                    self.tokens.keyword("}")?;
                    let name = format!("{}_end", self.joints[index].name);
                    self.joints.push(BvhJoint {
                        name,
                        parent: Some(index),
                        offset,
                        channels: Vec::new(),
                        first_channel: self.channel_count,
                        is_end_site: true,
                    });
                }
                other => {
                    return Err(unexpected(
                        other,
                        "\"JOINT\", \"End Site\" or \"}\"",
                        self.tokens.line,
                    ));
                }
            }
        }
    }

    fn offset(&mut self) -> Result<Vec3, MotionError> {
        Ok(Vec3::new(
            self.tokens.number("an offset")?,
            self.tokens.number("an offset")?,
            self.tokens.number("an offset")?,
        ))
    }
}

/// Parses a BVH file (see the [module doc](super) for what is accepted).
pub fn read_bvh(bytes: &[u8]) -> Result<BvhClip, MotionError> {
    let mut parser = Parser {
        tokens: Tokens::new(bytes),
        joints: Vec::new(),
        channel_count: 0,
    };
    parser.tokens.keyword("HIERARCHY")?;
    loop {
        match parser.tokens.next() {
            Some((t, _)) if t.eq_ignore_ascii_case("ROOT") => {
                let (name, _) = parser.tokens.word("a root name")?;
                parser.joint_body(name.to_owned(), None, 0)?;
            }
            Some((t, _)) if t.eq_ignore_ascii_case("MOTION") && !parser.joints.is_empty() => break,
            other => {
                return Err(unexpected(
                    other,
                    "\"ROOT\" or \"MOTION\"",
                    parser.tokens.line,
                ));
            }
        }
    }
    let Parser {
        mut tokens,
        joints,
        channel_count,
    } = parser;

    // "Frames:" may be glued to its number ("Frames:100") or not.
    let (t, line) = tokens.word("\"Frames:\"")?;
    let declared_token = match t.get(..7) {
        Some(head) if head.eq_ignore_ascii_case("Frames:") && t.len() > 7 => &t[7..],
        _ if t.eq_ignore_ascii_case("Frames:") => tokens.word("a frame count")?.0,
        _ => {
            return Err(MotionError::BvhSyntax {
                line,
                expected: "\"Frames:\"".to_owned(),
                found: t.to_owned(),
            });
        }
    };
    let declared: usize = declared_token.parse().map_err(|_| MotionError::BvhSyntax {
        line,
        expected: "a frame count".to_owned(),
        found: declared_token.to_owned(),
    })?;
    tokens.keyword("Frame")?;
    let (t, line) = tokens.word("\"Time:\"")?;
    let frame_time = match t.get(..5) {
        Some(head) if head.eq_ignore_ascii_case("Time:") && t.len() > 5 => {
            parse_number(&t[5..], line, "a frame time")?
        }
        _ if t.eq_ignore_ascii_case("Time:") => tokens.number("a frame time")?,
        _ => {
            return Err(MotionError::BvhSyntax {
                line,
                expected: "\"Time:\"".to_owned(),
                found: t.to_owned(),
            });
        }
    };
    if frame_time <= 0.0 {
        return Err(MotionError::BvhSyntax {
            line,
            expected: "a positive frame time".to_owned(),
            found: frame_time.to_string(),
        });
    }

    let mut frames = Vec::with_capacity(declared.min(1 << 20));
    if channel_count == 0 {
        // Nothing to read per frame: the header is all there is. Cap the
        // count so a hostile header cannot make us allocate without bound.
        if declared > MAX_EMPTY_FRAMES {
            return Err(MotionError::BvhSyntax {
                line,
                expected: format!(
                    "at most {MAX_EMPTY_FRAMES} frames in a hierarchy without channels"
                ),
                found: declared.to_string(),
            });
        }
        frames.resize(declared, Vec::new());
    } else {
        let mut row = Vec::with_capacity(channel_count);
        let mut row_line = 0;
        while let Some((t, line)) = tokens.next() {
            if row.is_empty() {
                row_line = line;
            }
            row.push(parse_number(t, line, "a frame value")?);
            if row.len() == channel_count {
                frames.push(std::mem::replace(
                    &mut row,
                    Vec::with_capacity(channel_count),
                ));
            }
        }
        if !row.is_empty() {
            return Err(MotionError::BvhFrameLength {
                line: row_line,
                frame: frames.len(),
                expected: channel_count,
                found: row.len(),
            });
        }
    }
    let mut warnings = Vec::new();
    if frames.len() != declared {
        warnings.push(BvhWarning::FrameCountMismatch {
            declared,
            found: frames.len(),
        });
    }
    Ok(BvhClip {
        joints,
        frame_time,
        frames,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO_JOINTS: &str = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\n JOINT Leg{\n  OFFSET 0 -1 0\n  CHANNELS 1 Zrotation\n  End Site\n  {\n   OFFSET 0 -1 0\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: .5\n1 2 3 0 0 0 90\n1 2 3 90 0 0\n0\n";

    #[test]
    fn parses_hierarchy_and_chunks_frames_across_lines() {
        let clip = read_bvh(TWO_JOINTS.as_bytes()).unwrap();
        assert_eq!(clip.joints.len(), 3);
        assert_eq!(clip.joints[2].name, "Leg_end");
        assert!(clip.joints[2].is_end_site);
        assert_eq!(clip.channel_count(), 7);
        assert_eq!(clip.frames.len(), 2);
        assert!(clip.warnings.is_empty());
        assert!((clip.fps() - 2.0).abs() < 1e-6);
        // Frame 0: the leg turns 90° about z, so its end site swings from −y to +x.
        let p = clip.world_positions(0).unwrap();
        assert!(
            (p[2] - Vec3::new(1.0 + 1.0, 2.0 - 1.0, 3.0)).length() < 1e-5,
            "{:?}",
            p[2]
        );
        // Frame 1: the root yaws 90° about y; the leg points straight down.
        let p = clip.world_positions(1).unwrap();
        assert!((p[2] - Vec3::new(1.0, 0.0, 3.0)).length() < 1e-5);
        assert!(clip.world_positions(2).is_err());
    }

    #[test]
    fn errors_carry_line_numbers() {
        let bad = TWO_JOINTS.replace("CHANNELS 1 Zrotation", "CHANNELS 1 Wrotation");
        let err = read_bvh(bad.as_bytes()).unwrap_err();
        assert!(
            matches!(err, MotionError::BvhSyntax { line: 8, .. }),
            "{err}"
        );
        let short = TWO_JOINTS.replace("\n0\n", "\n");
        let err = read_bvh(short.as_bytes()).unwrap_err();
        assert!(
            matches!(
                err,
                MotionError::BvhFrameLength {
                    line: 19,
                    frame: 1,
                    found: 6,
                    ..
                }
            ),
            "{err}"
        );
        assert!(read_bvh(b"").is_err());
        assert!(read_bvh(TWO_JOINTS.replace(".5", "nan").as_bytes()).is_err());
    }

    #[test]
    fn frame_count_mismatch_is_a_warning() {
        let extra = TWO_JOINTS.replace("Frames: 2", "Frames: 1");
        let clip = read_bvh(extra.as_bytes()).unwrap();
        assert_eq!(clip.frames.len(), 2);
        assert_eq!(
            clip.warnings,
            vec![BvhWarning::FrameCountMismatch {
                declared: 1,
                found: 2
            }]
        );
    }

    #[test]
    fn deep_nesting_is_rejected_without_overflow() {
        let mut text = String::from("HIERARCHY\nROOT a\n{ OFFSET 0 0 0 CHANNELS 0\n");
        for _ in 0..10_000 {
            text.push_str("JOINT b { OFFSET 0 0 0 CHANNELS 0\n");
        }
        assert!(read_bvh(text.as_bytes()).is_err());
    }
}
