//! Stanford PLY, ASCII and binary (little or big endian), read by hand: the
//! format is small and the crates for it pull in far more than we need.
//!
//! Supported: a `vertex` element with scalar `x`, `y`, `z` properties of any
//! numeric type, and a `face` element with a list property `vertex_indices`
//! (or `vertex_index`) of any integer count and index type. Polygons are
//! fan-triangulated. Every other element and property (normals, colours,
//! texture coordinates, Gaussian-splat fields, edges) is parsed and skipped.

use glam::Vec3;

use super::{MeshError, RawMesh};

/// Longest header accepted; real headers are a few hundred bytes.
const MAX_HEADER_BYTES: usize = 64 * 1024;

/// Encoding of the PLY body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(word: &str) -> Option<Scalar> {
        Some(match word {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }
}

/// One property of an element.
#[derive(Debug, Clone, PartialEq)]
enum Property {
    Scalar {
        name: String,
        ty: Scalar,
    },
    List {
        name: String,
        count: Scalar,
        item: Scalar,
    },
}

impl Property {
    fn name(&self) -> &str {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }
}

/// One element declaration.
#[derive(Debug, Clone, PartialEq)]
struct Element {
    name: String,
    /// 1-based header line of the declaration, for errors.
    line: usize,
    count: usize,
    properties: Vec<Property>,
}

/// The parsed header and where the body starts.
#[derive(Debug)]
struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    body_start: usize,
}

fn header_error(name: &str, line: usize, reason: impl Into<String>) -> MeshError {
    MeshError::PlyHeader {
        name: name.to_string(),
        line,
        reason: reason.into(),
    }
}

fn parse_header(name: &str, bytes: &[u8]) -> Result<Header, MeshError> {
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut pos = 0;
    let mut line_number = 0;
    loop {
        if pos >= bytes.len() || pos > MAX_HEADER_BYTES {
            return Err(header_error(name, line_number, "no end_header line"));
        }
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |i| pos + i);
        let raw_line = &bytes[pos..end];
        pos = (end + 1).min(bytes.len());
        line_number += 1;
        let line = std::str::from_utf8(raw_line)
            .map_err(|_| header_error(name, line_number, "header is not ASCII text"))?
            .trim_end_matches('\r');
        let words: Vec<&str> = line.split_whitespace().collect();
        if line_number == 1 {
            if words != ["ply"] {
                return Err(header_error(name, 1, "file does not start with `ply`"));
            }
            continue;
        }
        match words.as_slice() {
            ["end_header"] => break,
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", kind, _version] => {
                encoding = Some(match *kind {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::BinaryLittleEndian,
                    "binary_big_endian" => Encoding::BinaryBigEndian,
                    other => {
                        return Err(header_error(
                            name,
                            line_number,
                            format!("unknown format `{other}`"),
                        ));
                    }
                });
            }
            ["element", element_name, count] => {
                let count = count.parse().map_err(|_| {
                    header_error(name, line_number, format!("bad element count `{count}`"))
                })?;
                elements.push(Element {
                    name: element_name.to_string(),
                    line: line_number,
                    count,
                    properties: Vec::new(),
                });
            }
            ["property", "list", count, item, prop_name] => {
                let bad_type =
                    |word: &str| header_error(name, line_number, format!("bad list type `{word}`"));
                let count_ty = Scalar::parse(count)
                    .filter(|ty| ty.is_integer())
                    .ok_or_else(|| bad_type(count))?;
                let item_ty = Scalar::parse(item).ok_or_else(|| bad_type(item))?;
                let property = Property::List {
                    name: prop_name.to_string(),
                    count: count_ty,
                    item: item_ty,
                };
                push_property(name, line_number, &mut elements, property)?;
            }
            ["property", ty, prop_name] => {
                let ty = Scalar::parse(ty).ok_or_else(|| {
                    header_error(name, line_number, format!("unknown property type `{ty}`"))
                })?;
                let property = Property::Scalar {
                    name: prop_name.to_string(),
                    ty,
                };
                push_property(name, line_number, &mut elements, property)?;
            }
            _ => {
                return Err(header_error(
                    name,
                    line_number,
                    format!("unrecognised header line `{line}`"),
                ));
            }
        }
    }
    let encoding = encoding.ok_or_else(|| header_error(name, line_number, "no format line"))?;
    Ok(Header {
        encoding,
        elements,
        body_start: pos,
    })
}

fn push_property(
    name: &str,
    line: usize,
    elements: &mut [Element],
    property: Property,
) -> Result<(), MeshError> {
    let element = elements
        .last_mut()
        .ok_or_else(|| header_error(name, line, "property before any element"))?;
    element.properties.push(property);
    Ok(())
}

/// Reads scalars from the body in either encoding.
enum Body<'a> {
    Ascii {
        lines: std::str::Lines<'a>,
        words: std::str::SplitWhitespace<'a>,
        len: usize,
    },
    Binary {
        bytes: &'a [u8],
        pos: usize,
        big_endian: bool,
    },
}

impl<'a> Body<'a> {
    fn new(encoding: Encoding, bytes: &'a [u8]) -> Result<Body<'a>, String> {
        Ok(match encoding {
            Encoding::Ascii => {
                let text = std::str::from_utf8(bytes).map_err(|_| "ascii body is not text")?;
                Body::Ascii {
                    lines: text.lines(),
                    words: "".split_whitespace(),
                    len: text.len(),
                }
            }
            Encoding::BinaryLittleEndian | Encoding::BinaryBigEndian => Body::Binary {
                bytes,
                pos: 0,
                big_endian: encoding == Encoding::BinaryBigEndian,
            },
        })
    }

    /// Reads one value of type `ty` as f64 (exact for every PLY integer type).
    fn read(&mut self, ty: Scalar) -> Result<f64, String> {
        match self {
            Body::Ascii { lines, words, .. } => loop {
                if let Some(word) = words.next() {
                    let value: f64 = word
                        .parse()
                        .map_err(|_| format!("`{word}` is not a number"))?;
                    if ty.is_integer() && value.fract() != 0.0 {
                        return Err(format!("`{word}` is not an integer"));
                    }
                    return Ok(value);
                }
                match lines.next() {
                    Some(line) => *words = line.split_whitespace(),
                    None => return Err("unexpected end of data".to_string()),
                }
            },
            Body::Binary {
                bytes,
                pos,
                big_endian,
            } => {
                let size = ty.size();
                let chunk = bytes
                    .get(*pos..*pos + size)
                    .ok_or_else(|| "unexpected end of data".to_string())?;
                *pos += size;
                let mut buf = [0u8; 8];
                buf[..size].copy_from_slice(chunk);
                if *big_endian {
                    buf[..size].reverse();
                }
                let [b0, b1, b2, b3, ..] = buf;
                Ok(match ty {
                    Scalar::I8 => f64::from(b0 as i8),
                    Scalar::U8 => f64::from(b0),
                    Scalar::I16 => f64::from(i16::from_le_bytes([b0, b1])),
                    Scalar::U16 => f64::from(u16::from_le_bytes([b0, b1])),
                    Scalar::I32 => f64::from(i32::from_le_bytes([b0, b1, b2, b3])),
                    Scalar::U32 => f64::from(u32::from_le_bytes([b0, b1, b2, b3])),
                    Scalar::F32 => f64::from(f32::from_le_bytes([b0, b1, b2, b3])),
                    Scalar::F64 => f64::from_le_bytes(buf),
                })
            }
        }
    }

    /// Bytes left (the whole text for ASCII), to cap allocations claimed by
    /// the header.
    fn remaining_hint(&self) -> usize {
        match self {
            Body::Ascii { len, .. } => *len,
            Body::Binary { bytes, pos, .. } => bytes.len().saturating_sub(*pos),
        }
    }
}

/// Parses PLY bytes into a raw mesh in the file's axes and units.
pub(super) fn parse(name: &str, bytes: &[u8], max_vertices: usize) -> Result<RawMesh, MeshError> {
    let header = parse_header(name, bytes)?;
    let mut body = Body::new(header.encoding, &bytes[header.body_start..]).map_err(|reason| {
        MeshError::PlyData {
            name: name.to_string(),
            element: "body".to_string(),
            index: 0,
            reason,
        }
    })?;
    let mut raw = RawMesh::default();
    let mut saw_vertex = false;
    let mut short_faces = 0usize;
    for element in &header.elements {
        let data_error = |index: usize, reason: String| MeshError::PlyData {
            name: name.to_string(),
            element: element.name.clone(),
            index,
            reason,
        };
        if element.properties.is_empty() {
            continue;
        }
        match element.name.as_str() {
            "vertex" if !saw_vertex => {
                saw_vertex = true;
                if element.count > max_vertices {
                    return Err(MeshError::TooManyVertices {
                        name: name.to_string(),
                        count: element.count,
                        max: max_vertices,
                    });
                }
                let slots = ["x", "y", "z"].map(|axis| {
                    element
                        .properties
                        .iter()
                        .position(|p| matches!(p, Property::Scalar { name, .. } if name == axis))
                });
                let [Some(ix), Some(iy), Some(iz)] = slots else {
                    return Err(header_error(
                        name,
                        element.line,
                        "vertex element lacks scalar x, y and z properties",
                    ));
                };
                raw.positions
                    .reserve(element.count.min(body.remaining_hint() / 3));
                for index in 0..element.count {
                    let mut xyz = [0f32; 3];
                    for (slot, property) in element.properties.iter().enumerate() {
                        let value = read_property(&mut body, property)
                            .map_err(|reason| data_error(index, reason))?;
                        // Narrowing to f32 is the mesh's storage precision.
                        let value = value.unwrap_or(0.0) as f32;
                        if slot == ix {
                            xyz[0] = value;
                        } else if slot == iy {
                            xyz[1] = value;
                        } else if slot == iz {
                            xyz[2] = value;
                        }
                    }
                    raw.positions.push(Vec3::from_array(xyz));
                }
            }
            "face" => {
                let list_slot = element.properties.iter().position(|p| {
                    matches!(p, Property::List { name, .. } if name == "vertex_indices" || name == "vertex_index")
                });
                let Some(list_slot) = list_slot else {
                    return Err(header_error(
                        name,
                        element.line,
                        "face element lacks a vertex_indices list",
                    ));
                };
                raw.faces
                    .reserve(element.count.min(body.remaining_hint() / 4));
                let mut polygon: Vec<u32> = Vec::new();
                let vertex_count = raw.positions.len();
                for index in 0..element.count {
                    for (slot, property) in element.properties.iter().enumerate() {
                        if slot == list_slot {
                            read_polygon(&mut body, property, vertex_count, &mut polygon).map_err(
                                |e| match e {
                                    PolygonError::Data(reason) => data_error(index, reason),
                                    PolygonError::OutOfRange(bad) => {
                                        MeshError::FaceIndexOutOfRange {
                                            name: name.to_string(),
                                            location: format!("face {index}"),
                                            index: bad,
                                            vertex_count,
                                        }
                                    }
                                },
                            )?;
                        } else {
                            read_property(&mut body, property)
                                .map_err(|reason| data_error(index, reason))?;
                        }
                    }
                    if polygon.len() < 3 {
                        short_faces += 1;
                        continue;
                    }
                    raw.faces.extend(
                        (1..polygon.len() - 1).map(|k| [polygon[0], polygon[k], polygon[k + 1]]),
                    );
                }
            }
            _ => {
                for index in 0..element.count {
                    for property in &element.properties {
                        read_property(&mut body, property)
                            .map_err(|reason| data_error(index, reason))?;
                    }
                }
            }
        }
    }
    if short_faces > 0 {
        raw.warnings.push(format!(
            "skipped {short_faces} ply faces with fewer than 3 vertices"
        ));
    }
    Ok(raw)
}

/// Reads (and for lists, discards) one property; returns scalars.
fn read_property(body: &mut Body<'_>, property: &Property) -> Result<Option<f64>, String> {
    match property {
        Property::Scalar { ty, .. } => body.read(*ty).map(Some),
        Property::List { count, item, .. } => {
            let n = read_count(body, *count)?;
            for _ in 0..n {
                body.read(*item)?;
            }
            Ok(None)
        }
    }
}

fn read_count(body: &mut Body<'_>, ty: Scalar) -> Result<usize, String> {
    let n = body.read(ty)?;
    if n < 0.0 {
        return Err(format!("negative list length {n}"));
    }
    // An integer type read exactly, non-negative: the cast is exact.
    Ok(n as usize)
}

/// Why a face's index list could not be read.
enum PolygonError {
    /// The bytes do not match the header.
    Data(String),
    /// An index (as written) names no vertex.
    OutOfRange(i64),
}

/// Reads a face's index list into `polygon`, checking each index.
fn read_polygon(
    body: &mut Body<'_>,
    property: &Property,
    vertex_count: usize,
    polygon: &mut Vec<u32>,
) -> Result<(), PolygonError> {
    polygon.clear();
    let Property::List { count, item, .. } = property else {
        return Err(PolygonError::Data(format!(
            "{} is not a list",
            property.name()
        )));
    };
    if !item.is_integer() {
        return Err(PolygonError::Data(format!(
            "{} holds non-integer indices",
            property.name()
        )));
    }
    let n = read_count(body, *count).map_err(PolygonError::Data)?;
    for _ in 0..n {
        // An integer type read exactly into f64, so the cast is exact.
        let value = body.read(*item).map_err(PolygonError::Data)? as i64;
        match u32::try_from(value) {
            Ok(index) if (index as usize) < vertex_count => polygon.push(index),
            _ => return Err(PolygonError::OutOfRange(value)),
        }
    }
    Ok(())
}
