//! Reading delimited text tables the way real loggers write them: CRLF or
//! LF, a missing final newline, `#` comment lines, a header or none, `,`,
//! `, ` or whitespace separators, and trailing empty fields.

use super::PoseLogError;

/// The field separator of a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Delimiter {
    /// `,` with optional spaces around fields.
    Comma,
    /// Runs of spaces or tabs.
    Whitespace,
}

/// Decodes UTF-8 (dropping a byte-order mark).
pub(crate) fn decode<'a>(file: &str, bytes: &'a [u8]) -> Result<&'a str, PoseLogError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    std::str::from_utf8(bytes).map_err(|e| {
        let line = 1 + bytes[..e.valid_up_to()]
            .iter()
            .filter(|b| **b == b'\n')
            .count();
        PoseLogError::Syntax {
            file: file.to_string(),
            line,
            message: format!("not UTF-8 text (byte {})", e.valid_up_to()),
        }
    })
}

/// Non-blank, non-comment lines with their 1-based line numbers, `\r`
/// removed.
pub(crate) fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.split('\n').enumerate().filter_map(|(i, line)| {
        let line = line.strip_suffix('\r').unwrap_or(line);
        let trimmed = line.trim_ascii();
        (!trimmed.is_empty() && !trimmed.starts_with('#')).then_some((i + 1, line))
    })
}

/// An upper bound on the rows of a text (its line count), for reserving.
pub(crate) fn line_count(text: &str) -> usize {
    text.bytes().filter(|b| *b == b'\n').count() + 1
}

/// The separator a data line uses.
pub(crate) fn detect_delimiter(line: &str) -> Delimiter {
    if line.contains(',') {
        Delimiter::Comma
    } else {
        Delimiter::Whitespace
    }
}

/// Splits a line into trimmed fields, dropping trailing empty ones.
pub(crate) fn split_fields<'a>(line: &'a str, delimiter: Delimiter, out: &mut Vec<&'a str>) {
    out.clear();
    // One pass over the bytes; splitting at ASCII separators keeps every
    // slice on a char boundary.
    let bytes = line.as_bytes();
    let mut start = 0;
    match delimiter {
        Delimiter::Comma => {
            for (i, &b) in bytes.iter().enumerate() {
                if b == b',' {
                    out.push(line[start..i].trim_ascii());
                    start = i + 1;
                }
            }
            out.push(line[start..].trim_ascii());
        }
        Delimiter::Whitespace => {
            for (i, &b) in bytes.iter().enumerate() {
                if b == b' ' || b == b'\t' {
                    if i > start {
                        out.push(&line[start..i]);
                    }
                    start = i + 1;
                }
            }
            if bytes.len() > start {
                out.push(&line[start..]);
            }
        }
    }
    while out.last().is_some_and(|f| f.is_empty()) {
        out.pop();
    }
}

/// Parses one numeric field, naming the column on failure.
pub(crate) fn number(
    file: &str,
    line: usize,
    column: &dyn Fn() -> String,
    text: &str,
) -> Result<f64, PoseLogError> {
    text.parse::<f64>().map_err(|_| PoseLogError::NotANumber {
        file: file.to_string(),
        line,
        column: column(),
        text: text.to_string(),
    })
}

/// Parses the given columns of a row; `names` label them in errors.
pub(crate) fn numbers<const N: usize>(
    file: &str,
    line: usize,
    fields: &[&str],
    first: usize,
    names: &[&str; N],
) -> Result<[f64; N], PoseLogError> {
    let mut out = [0.0; N];
    for (k, slot) in out.iter_mut().enumerate() {
        let text = fields.get(first + k).copied().unwrap_or("");
        *slot = number(file, line, &|| names[k].to_string(), text)?;
    }
    Ok(out)
}

/// How to read a table's rows.
pub(crate) struct TableShape<'s> {
    /// The separator.
    pub delimiter: Delimiter,
    /// The first data line is a header.
    pub skip_header: bool,
    /// Whether a row with this many fields is valid.
    pub accept: &'s dyn Fn(usize) -> bool,
    /// The accepted counts, for errors (e.g. `9 or 13-15`).
    pub expected: &'s str,
}

/// One data row of a table.
pub(crate) struct Row<'a> {
    /// 1-based line number.
    pub line: usize,
    /// The fields, trailing empty ones removed.
    pub fields: &'a [&'a str],
}

/// Reads every data row of a table, checking the field count. A last line
/// that is short and has no final newline is the tail of an interrupted
/// write: it is dropped with a warning instead of failing the file.
pub(crate) fn for_each_row(
    file: &str,
    text: &str,
    shape: &TableShape<'_>,
    warnings: &mut Vec<String>,
    mut on_row: impl FnMut(Row<'_>) -> Result<(), PoseLogError>,
) -> Result<(), PoseLogError> {
    let mut fields = Vec::with_capacity(16);
    let mut lines = data_lines(text).peekable();
    if shape.skip_header {
        lines.next();
    }
    let unterminated = !text.ends_with('\n');
    while let Some((line, body)) = lines.next() {
        split_fields(body, shape.delimiter, &mut fields);
        if !(shape.accept)(fields.len()) {
            if lines.peek().is_none() && unterminated {
                warnings.push(format!(
                    "last line {line} has {} fields and no newline (an interrupted write); dropped",
                    fields.len()
                ));
                break;
            }
            return Err(PoseLogError::WrongColumns {
                file: file.to_string(),
                line,
                expected: shape.expected.to_string(),
                found: fields.len(),
            });
        }
        on_row(Row {
            line,
            fields: &fields,
        })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_trimmed_and_trailing_empties_dropped() {
        let mut out = Vec::new();
        split_fields("1, 2,3 , , ", Delimiter::Comma, &mut out);
        assert_eq!(out, ["1", "2", "3"]);
        split_fields("1 2\t3 ", Delimiter::Whitespace, &mut out);
        assert_eq!(out, ["1", "2", "3"]);
    }

    #[test]
    fn comments_blank_lines_and_crlf_are_skipped() {
        let lines: Vec<_> = data_lines("# c\r\n1,2\r\n\r\n3,4").collect();
        assert_eq!(lines, [(2, "1,2"), (4, "3,4")]);
    }
}
