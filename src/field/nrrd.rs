//! NRRD volumes (`.nrrd` with the data attached, `.nhdr` with it in other files): the reader
//! turns one into a [`Volume`] with the file's own geometry, the writer stores one as f32.
//!
//! What is read: the text header (magic `NRRD0001` to `NRRD0005`, `field: value` lines, `#`
//! comments, `key:=value` lines skipped), 3D data (or 4D with a leading axis of size 1), the
//! eight integer and float types up to 32 bits and `double` (converted to f32), `raw`, `gzip`
//! and `bzip2` encodings, either endianness, `line skip` and `byte skip` (`-1`: the data is the
//! last bytes of the file, or of the decompressed stream), `data file` as one file, `LIST` or a printf pattern (relative to the header),
//! and the geometry from `spacings` or from `space directions` and `space origin` whose axes
//! run along the world axes in any order and either way (reordered on load by `orient`) or
//! not (a rotated or sheared frame, kept as it is).
//!
//! Invariants: the sample count and the memory it needs are checked against the budget before
//! anything is allocated; the samples are decoded in fixed-size chunks straight into the
//! output, so a gzip stream that inflates to more than the sizes say is refused after one
//! extra chunk, never held; a raw part must have exactly the bytes the sizes need.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use bzip2::read::BzDecoder;
use bzip2::write::BzEncoder;
use flate2::Compression;
use flate2::read::GzDecoder;
use flate2::write::GzEncoder;
use glam::DVec3;

use super::decode::{
    CHUNK, HeaderKeys, HeaderLines, Line, MAX_HEADER, Sample, Samples, clip, data_part, decompress,
    fill, sizes, stream, stream_error, three_or_four,
};
use super::orient::{self, FileFrame, reorient};
use super::volume::check_dims;
use super::{Frame, Volume};
use crate::error::{Error, Result};

/// Most data files one header may list.
const MAX_FILES: u64 = 1 << 16;

/// How the samples are stored in the data file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Encoding {
    Raw,
    Gzip,
    Bzip2,
}

fn parse_type(s: &str) -> Option<Sample> {
    let words: Vec<&str> = s.split_whitespace().collect();
    Some(match words.join(" ").to_ascii_lowercase().as_str() {
        "signed char" | "int8" | "int8_t" | "i8" => Sample::I8,
        "uchar" | "unsigned char" | "uint8" | "uint8_t" | "u8" => Sample::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t"
        | "i16" => Sample::I16,
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" | "u16" => {
            Sample::U16
        }
        "int" | "signed int" | "int32" | "int32_t" | "i32" => Sample::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" | "u32" => Sample::U32,
        "float" | "f32" => Sample::F32,
        "double" | "f64" => Sample::F64,
        _ => return None,
    })
}

fn type_name(s: Sample) -> &'static str {
    match s {
        Sample::I8 => "int8",
        Sample::U8 => "uint8",
        Sample::I16 => "int16",
        Sample::U16 => "uint16",
        Sample::I32 => "int32",
        Sample::U32 => "uint32",
        Sample::I64 => "int64",
        Sample::U64 => "uint64",
        Sample::F32 => "float",
        Sample::F64 => "double",
    }
}

/// Fields the format defines; the reader uses some and passes over the rest, and refuses a
/// field it does not know (more likely a typo than an extension).
const KNOWN_FIELDS: &[&str] = &[
    "dimension",
    "type",
    "block size",
    "blocksize",
    "encoding",
    "endian",
    "content",
    "min",
    "max",
    "old min",
    "oldmin",
    "old max",
    "oldmax",
    "data file",
    "datafile",
    "line skip",
    "lineskip",
    "byte skip",
    "byteskip",
    "number",
    "sample units",
    "sampleunits",
    "space",
    "space dimension",
    "space units",
    "space origin",
    "space directions",
    "measurement frame",
    "sizes",
    "spacings",
    "thicknesses",
    "axis mins",
    "axismins",
    "axis maxs",
    "axismaxs",
    "centers",
    "centerings",
    "labels",
    "units",
    "kinds",
];

/// The 3D spaces of the format; their 4D (time) variants are refused.
const SPACES_3D: &[&str] = &[
    "right-anterior-superior",
    "ras",
    "left-anterior-superior",
    "las",
    "left-posterior-superior",
    "lps",
    "scanner-xyz",
    "3d-right-handed",
    "3d-left-handed",
];

/// The header's lines: fields by their lower-case name with the line they are on, and the
/// file names that follow `data file: LIST`.
struct Lines<'a> {
    fields: HeaderKeys<'a>,
    list: Vec<String>,
    /// Where the data starts, when a blank line ended the header.
    data_at: Option<u64>,
}

fn read_lines(path: &Path) -> Result<Lines<'_>> {
    let bad = |msg: String| Error::Usage(format!("{}: {msg}", path.display()));
    let mut header = HeaderLines::open(path, "an NRRD file", "an NRRD header")?;
    let mut lines = Lines {
        fields: HeaderKeys::new(path, |field| format!("'{field}' field")),
        list: vec![],
        data_at: None,
    };
    let mut in_list = false;
    while let Some(Line {
        n,
        text: line,
        ended,
        next,
    }) = header.next_line()?
    {
        if n == 1 {
            check_magic(line).map_err(bad)?;
            continue;
        }
        if line.is_empty() && ended {
            lines.data_at = Some(next);
            break;
        }
        let Ok(line) = std::str::from_utf8(line) else {
            return Err(bad(format!("line {n} is not text")));
        };
        if line.starts_with('#') {
            continue;
        }
        if in_list {
            lines.list.push(line.trim().to_string());
            continue;
        }
        let Some((name, value)) = line.split_once(':') else {
            return Err(bad(format!(
                "line {n}: expected 'field: value', found '{}'",
                clip(line)
            )));
        };
        if value.starts_with('=') {
            continue; // key:=value, free-form metadata
        }
        let name = name.trim().to_ascii_lowercase();
        let value = value.trim().to_string();
        if !KNOWN_FIELDS.contains(&name.as_str()) {
            return Err(bad(format!("line {n}: unknown field '{}'", clip(&name))));
        }
        // Two spellings of one field count as the same field.
        let canonical = match name.as_str() {
            "datafile" => "data file",
            "lineskip" => "line skip",
            "byteskip" => "byte skip",
            other => other,
        }
        .to_string();
        if canonical == "data file" && value.split_whitespace().next() == Some("LIST") {
            in_list = true;
        }
        lines.fields.insert(n, &canonical, &value)?;
    }
    Ok(lines)
}

fn check_magic(line: &[u8]) -> std::result::Result<(), String> {
    match line {
        b"NRRD0001" | b"NRRD0002" | b"NRRD0003" | b"NRRD0004" | b"NRRD0005" => Ok(()),
        _ if line.starts_with(b"NRRD") => Err(format!(
            "NRRD version '{}' is not read (NRRD0001 to NRRD0005 are)",
            clip(&String::from_utf8_lossy(line))
        )),
        _ => Err("not an NRRD file (no NRRD000x magic on the first line)".into()),
    }
}

/// Reads a `.nrrd` or `.nhdr` file. `max_bytes` bounds the f32 samples that may be allocated.
pub fn read_nrrd(path: &Path, max_bytes: u64) -> Result<Volume> {
    let bad = |msg: String| Error::Usage(format!("{}: {msg}", path.display()));
    let lines = read_lines(path)?;
    let h = Header::parse(path, &lines)?;
    let first = h.dimension - 3;
    let spatial = [h.sizes[first], h.sizes[first + 1], h.sizes[first + 2]];
    let (dims, count) = check_dims(spatial, max_bytes).map_err(bad)?;

    // Each part is a file and where its data starts: after the header, or in data files.
    let parts: Vec<(PathBuf, u64)> = match (lines.fields.get("data file"), lines.data_at) {
        (Some((line, value)), _) => data_files(path, &h, line, value, &lines.list)
            .map_err(bad)?
            .into_iter()
            .map(|f| (f, 0))
            .collect(),
        (None, Some(at)) => vec![(path.to_path_buf(), at)],
        (None, None) => {
            return Err(bad(
                "the header has no data file and does not end with a blank line before the data"
                    .into(),
            ));
        }
    };
    let bytes = count as u64 * h.sample.bytes() as u64;
    let per_part = bytes / parts.len() as u64;
    let mut out = Samples {
        sample: h.sample,
        big_endian: h.big_endian,
        count,
        data: Vec::new(),
    };
    for (part, start) in &parts {
        read_part(path, part, *start, &h, per_part, &mut out)?;
    }
    debug_assert_eq!(out.data.len(), count);
    reorient(dims, out.data, &h.frame).map_err(bad)
}

/// What the header says, checked.
struct Header {
    dimension: usize,
    sizes: Vec<u64>,
    sample: Sample,
    big_endian: bool,
    encoding: Encoding,
    /// Where the file puts its nodes (reordered to isocast's frame once read).
    frame: FileFrame,
    line_skip: u64,
    /// `-1`: the data is the last bytes of the file (raw only).
    byte_skip: i64,
}

impl Header {
    fn parse(path: &Path, lines: &Lines) -> Result<Header> {
        let fields = &lines.fields;

        let (l, v) = fields.need("type")?;
        let sample = parse_type(v).ok_or_else(|| {
            fields.bad(
                l,
                "type",
                format!(
                    "'{}' is not read (signed or unsigned char, short, int, float, double)",
                    clip(v)
                ),
            )
        })?;

        let (l, v) = fields.need("dimension")?;
        let dimension = three_or_four(v, "dimension 3, or 4 with a leading axis of size 1")
            .map_err(|m| fields.bad(l, "dimension", m))?;
        let (l, v) = fields.need("sizes")?;
        let sizes = sizes(v, dimension, &format!("dimension {dimension}"))
            .map_err(|m| fields.bad(l, "sizes", m))?;
        if dimension == 4 && sizes[0] != 1 {
            return Err(fields.bad(
                l,
                "sizes",
                format!("{sizes:?}: a 4D file is read only when its first axis has size 1"),
            ));
        }
        // The three spatial axes: all of them, or all but the leading size-1 axis.
        let first = dimension - 3;

        let (l, v) = fields.need("encoding")?;
        let encoding = match v.to_ascii_lowercase().as_str() {
            "raw" => Encoding::Raw,
            "gzip" | "gz" => Encoding::Gzip,
            "bzip2" | "bz2" => Encoding::Bzip2,
            "ascii" | "text" | "txt" | "hex" => {
                return Err(fields.bad(
                    l,
                    "encoding",
                    format!("'{v}' is not read (raw, gzip and bzip2 are)"),
                ));
            }
            _ => {
                return Err(fields.bad(
                    l,
                    "encoding",
                    format!(
                        "unknown encoding '{}' (raw, gzip and bzip2 are read)",
                        clip(v)
                    ),
                ));
            }
        };

        let big_endian = match fields.get("endian") {
            None if sample.bytes() == 1 => false,
            None => {
                return Err(Error::Usage(format!(
                    "{}: the header has no 'endian' field, which a {}-byte type needs",
                    path.display(),
                    sample.bytes()
                )));
            }
            Some((l, v)) => match v.to_ascii_lowercase().as_str() {
                "little" => false,
                "big" => true,
                _ => {
                    return Err(fields.bad(
                        l,
                        "endian",
                        format!("expected little or big, found '{}'", clip(v)),
                    ));
                }
            },
        };

        let line_skip = match fields.get("line skip") {
            None => 0,
            Some((l, v)) => v.parse::<u64>().map_err(|_| {
                fields.bad(
                    l,
                    "line skip",
                    format!("'{}' is not a whole number >= 0", clip(v)),
                )
            })?,
        };
        let byte_skip = match fields.get("byte skip") {
            None => 0,
            Some((l, v)) => v.parse::<i64>().ok().filter(|&b| b >= -1).ok_or_else(|| {
                fields.bad(
                    l,
                    "byte skip",
                    format!("'{}' is not a whole number >= -1", clip(v)),
                )
            })?,
        };

        fields.only("space dimension", "3", "only 3D spaces are read")?;
        if let Some((l, v)) = fields.get("space")
            && !SPACES_3D.contains(&v.to_ascii_lowercase().as_str())
        {
            return Err(fields.bad(
                l,
                "space",
                format!("'{}' is not a 3D space ({})", clip(v), SPACES_3D.join(", ")),
            ));
        }

        let mut axes = [DVec3::X, DVec3::Y, DVec3::Z];
        match (fields.get("spacings"), fields.get("space directions")) {
            (Some((l, _)), Some(_)) => {
                return Err(fields.bad(
                    l,
                    "spacings",
                    "given together with space directions; a file has one or the other".into(),
                ));
            }
            (Some((l, v)), None) => {
                let s: Vec<f64> = v
                    .split_whitespace()
                    .map(|t| t.parse::<f64>().ok())
                    .collect::<Option<_>>()
                    .ok_or_else(|| {
                        fields.bad(l, "spacings", format!("'{}' are not numbers", clip(v)))
                    })?;
                if s.len() != dimension {
                    return Err(fields.bad(
                        l,
                        "spacings",
                        format!("{} numbers for dimension {dimension}", s.len()),
                    ));
                }
                for a in 0..3 {
                    let x = s[first + a];
                    if !(x.is_finite() && x > 0.0) {
                        return Err(fields.bad(
                            l,
                            "spacings",
                            format!(
                                "axis {} has spacing {x}; expected a positive number",
                                first + a
                            ),
                        ));
                    }
                    axes[a] *= x;
                }
            }
            (None, Some((l, v))) => {
                let dirs = vectors(v).map_err(|m| fields.bad(l, "space directions", m))?;
                if dirs.len() != dimension {
                    return Err(fields.bad(
                        l,
                        "space directions",
                        format!("{} entries for dimension {dimension}", dirs.len()),
                    ));
                }
                for a in 0..3 {
                    let Some(dir) = dirs[first + a] else {
                        return Err(fields.bad(
                            l,
                            "space directions",
                            format!("spatial axis {} has none", first + a),
                        ));
                    };
                    axes[a] = dir;
                }
                // Flipped and permuted axes are reordered once the samples are read; a
                // degenerate frame is refused here, before any data is read.
                let frame = FileFrame {
                    origin: DVec3::ZERO,
                    axes,
                };
                orient::check(&frame).map_err(|m| fields.bad(l, "space directions", m))?;
            }
            (None, None) => {}
        }

        let origin = match fields.get("space origin") {
            None => DVec3::ZERO,
            Some((l, v)) => match vectors(v).map_err(|m| fields.bad(l, "space origin", m))?[..] {
                [Some(o)] => o,
                _ => {
                    return Err(fields.bad(
                        l,
                        "space origin",
                        format!("expected one vector (x,y,z), found '{}'", clip(v)),
                    ));
                }
            },
        };

        Ok(Header {
            dimension,
            sizes,
            sample,
            big_endian,
            encoding,
            frame: FileFrame { origin, axes },
            line_skip,
            byte_skip,
        })
    }
}

/// Parses `(x,y,z)` vectors and `none` entries separated by white space.
fn vectors(v: &str) -> std::result::Result<Vec<Option<DVec3>>, String> {
    let mut out = vec![];
    let mut rest = v.trim_start();
    while !rest.is_empty() {
        if let Some(body) = rest.strip_prefix('(') {
            let Some(close) = body.find(')') else {
                return Err(format!("'{}' has no closing parenthesis", clip(rest)));
            };
            let c: Vec<f64> = body[..close]
                .split(',')
                .map(|x| x.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
                .collect::<Option<_>>()
                .ok_or_else(|| {
                    format!(
                        "'({})' is not a vector of finite numbers",
                        clip(&body[..close])
                    )
                })?;
            let [x, y, z] = c[..] else {
                return Err(format!(
                    "'({})' has {} components; only 3D spaces are read",
                    clip(&body[..close]),
                    c.len()
                ));
            };
            out.push(Some(DVec3::new(x, y, z)));
            rest = body[close + 1..].trim_start();
        } else {
            let end = rest.find(char::is_whitespace).unwrap_or(rest.len());
            if !rest[..end].eq_ignore_ascii_case("none") {
                return Err(format!(
                    "expected (x,y,z) or none, found '{}'",
                    clip(&rest[..end])
                ));
            }
            out.push(None);
            rest = rest[end..].trim_start();
        }
    }
    Ok(out)
}

/// The data files named by `data file:`, relative to the header's folder.
fn data_files(
    path: &Path,
    h: &Header,
    line: usize,
    value: &str,
    list: &[String],
) -> std::result::Result<Vec<PathBuf>, String> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let words: Vec<&str> = value.split_whitespace().collect();
    let bad = |msg: String| format!("line {line}: data file: {msg}");
    let subdim = |w: Option<&&str>| -> std::result::Result<usize, String> {
        match w {
            None => Ok(h.dimension - 1),
            Some(s) => s
                .parse::<usize>()
                .ok()
                .filter(|d| (1..=h.dimension).contains(d))
                .ok_or_else(|| {
                    bad(format!(
                        "sub-dimension '{}' is not 1 to {}",
                        clip(s),
                        h.dimension
                    ))
                }),
        }
    };
    let (names, subdim): (Vec<String>, usize) = if words.first() == Some(&"LIST") {
        if words.len() > 2 {
            return Err(bad(format!(
                "'{}': expected LIST [sub-dimension]",
                clip(value)
            )));
        }
        (
            list.iter().filter(|s| !s.is_empty()).cloned().collect(),
            subdim(words.get(1))?,
        )
    } else if words.len() >= 4 && words[0].contains('%') {
        let num = |s: &str| {
            s.parse::<i64>()
                .map_err(|_| bad(format!("'{}' is not a whole number", clip(s))))
        };
        let (min, max, step) = (num(words[1])?, num(words[2])?, num(words[3])?);
        if words.len() > 5 {
            return Err(bad(format!(
                "'{}': expected <format> <min> <max> <step> [sub-dimension]",
                clip(value)
            )));
        }
        let span = max
            .checked_sub(min)
            .ok_or_else(|| bad("the range overflows".into()))?;
        if step == 0 || (span != 0 && (span < 0) != (step < 0)) {
            return Err(bad(format!(
                "step {step} does not lead from {min} to {max}"
            )));
        }
        let n = (span / step) as u64 + 1;
        if n > MAX_FILES {
            return Err(bad(format!("{n} files, more than {MAX_FILES}")));
        }
        let names = (0..n as i64)
            .map(|i| printf(words[0], min + i * step))
            .collect::<std::result::Result<_, _>>()
            .map_err(bad)?;
        (names, subdim(words.get(4))?)
    } else {
        (vec![value.to_string()], h.dimension)
    };
    if names.is_empty() {
        return Err(bad("LIST names no files".into()));
    }
    if names.len() as u64 > MAX_FILES {
        return Err(bad(format!("{} files, more than {MAX_FILES}", names.len())));
    }
    // Each file holds one slab of the first `subdim` axes: as many files as the slower axes
    // have samples together.
    let slabs: u64 = h.sizes[subdim..].iter().product();
    if slabs != names.len() as u64 {
        return Err(bad(format!(
            "{} files, but sizes {:?} with sub-dimension {subdim} need {slabs}",
            names.len(),
            h.sizes
        )));
    }
    Ok(names.into_iter().map(|n| dir.join(n)).collect())
}

/// Expands the one integer conversion (`%d`, `%5d`, `%03d`, `%i`, `%u`) in `pattern`.
fn printf(pattern: &str, n: i64) -> std::result::Result<String, String> {
    let mut out = String::new();
    let mut chars = pattern.chars().peekable();
    let mut used = false;
    while let Some(c) = chars.next() {
        if c != '%' {
            out.push(c);
            continue;
        }
        if chars.peek() == Some(&'%') {
            chars.next();
            out.push('%');
            continue;
        }
        let mut spec = String::new();
        while let Some(&d) = chars.peek().filter(|d| d.is_ascii_digit()) {
            spec.push(d);
            chars.next();
        }
        match chars.next() {
            Some('d' | 'i' | 'u') if !used && spec.len() <= 3 => {
                let width: usize = spec.parse().unwrap_or(0);
                if spec.starts_with('0') {
                    out += &format!("{n:0width$}");
                } else {
                    out += &format!("{n:width$}");
                }
                used = true;
            }
            _ => {
                return Err(format!(
                    "'{}': expected one integer conversion such as %03d",
                    clip(pattern)
                ));
            }
        }
    }
    if used {
        Ok(out)
    } else {
        Err(format!("'{}' has no integer conversion", clip(pattern)))
    }
}

/// Skips `n` lines; returns the bytes passed, or `None` when the stream ends first.
fn skip_lines(r: &mut impl BufRead, n: u64) -> std::io::Result<Option<u64>> {
    let mut passed = 0;
    for _ in 0..n {
        let mut line = 0;
        loop {
            let buf = r.fill_buf()?;
            if buf.is_empty() {
                return Ok(None);
            }
            match buf.iter().position(|&b| b == b'\n') {
                Some(i) => {
                    r.consume(i + 1);
                    line += i as u64 + 1;
                    break;
                }
                None => {
                    let len = buf.len();
                    r.consume(len);
                    line += len as u64;
                }
            }
        }
        passed += line;
    }
    Ok(Some(passed))
}

/// Reads `want` bytes of samples from one data file, its data starting at byte `start`.
fn read_part(
    header: &Path,
    part: &Path,
    start: u64,
    h: &Header,
    want: u64,
    out: &mut Samples,
) -> Result<()> {
    let (name, len) = data_part(header, part)?;
    let bad = |msg: String| Error::Usage(format!("{name}: {msg}"));
    let io = |e: std::io::Error| Error::Usage(format!("{name}: {e}"));
    let mut file = BufReader::new(File::open(part).map_err(io)?);
    file.seek(SeekFrom::Start(start.min(len))).map_err(io)?;
    let skipped = skip_lines(&mut file, h.line_skip)
        .map_err(io)?
        .ok_or_else(|| {
            bad(format!(
                "line skip {} passes the end of the file (truncated?)",
                h.line_skip
            ))
        })?;
    let at = start + skipped;
    match h.encoding {
        Encoding::Raw => {
            let begin = if h.byte_skip == -1 {
                if len < at || len - at < want {
                    return Err(bad(format!(
                        "has {} bytes of data, fewer than the {want} that sizes {:?} of {} need (truncated)",
                        len.saturating_sub(at),
                        h.sizes,
                        type_name(h.sample)
                    )));
                }
                len - want
            } else {
                let begin = at.saturating_add(h.byte_skip as u64);
                let have = len.saturating_sub(begin);
                if len < begin || have < want {
                    return Err(bad(format!(
                        "has {have} bytes of data after the skips, fewer than the {want} that sizes {:?} of {} need (truncated)",
                        h.sizes,
                        type_name(h.sample)
                    )));
                }
                if have > want {
                    return Err(bad(format!(
                        "has {have} bytes of data after the skips, but sizes {:?} of {} need exactly {want}",
                        h.sizes,
                        type_name(h.sample)
                    )));
                }
                begin
            };
            file.seek(SeekFrom::Start(begin)).map_err(io)?;
            stream(&mut file, want, out).map_err(io)?.map_err(|got| {
                bad(format!(
                    "ends after {got} of {want} bytes of data (truncated)"
                ))
            })
        }
        Encoding::Gzip => compressed(GzDecoder::new(file), "gzip", h, want, out, &bad),
        Encoding::Bzip2 => compressed(BzDecoder::new(file), "bzip2", h, want, out, &bad),
    }
}

/// Decodes a compressed part into `out`: `byte skip` bytes of the decompressed stream are
/// passed over (for `-1`, all but its last `want` bytes, as pynrrd and teem read it), then
/// exactly `want` bytes of samples, and the stream must end there.
fn compressed(
    mut z: impl Read,
    what: &str,
    h: &Header,
    want: u64,
    out: &mut Samples,
    bad: &dyn Fn(String) -> Error,
) -> Result<()> {
    let corrupt = |e| bad(stream_error(what, e));
    let needs = format!("sizes {:?} of {} need", h.sizes, type_name(h.sample));
    let short = |got: u64| {
        bad(format!(
            "the {what} stream ends after {got} of the {want} bytes that {needs} (truncated)"
        ))
    };
    if h.byte_skip == -1 {
        // What comes before the data is a header of some other format: a bounded amount.
        let most = want.max(MAX_HEADER);
        let tail = last_bytes(&mut z, want, most).map_err(corrupt)?;
        let tail = match tail {
            Tail::Found(t) => t,
            Tail::Short(got) => return Err(short(got)),
            Tail::Long => {
                return Err(bad(format!(
                    "the {what} stream holds more than {most} bytes before the last {want} \
                     (byte skip -1 takes the data from the stream's end)"
                )));
            }
        };
        return stream(&mut &tail[..], want, out)
            .map_err(corrupt)?
            .map_err(short);
    }
    decompress(z, what, h.byte_skip as u64, want, &needs, out).map_err(bad)
}

/// The last bytes of a stream, or why not.
enum Tail {
    Found(Vec<u8>),
    /// The stream holds only this many bytes.
    Short(u64),
    /// More than the allowed bytes come before the last ones.
    Long,
}

/// The last `n` bytes of `r`, reading at most `before` bytes ahead of them. A window of at
/// most `2n` plus one chunk is held while the stream passes, so memory follows `n`, which the
/// sizes give and the budget has checked.
fn last_bytes(r: &mut impl Read, n: u64, before: u64) -> std::io::Result<Tail> {
    let n = n as usize;
    let mut window: Vec<u8> = Vec::new();
    let mut chunk = vec![0u8; CHUNK];
    let mut dropped = 0u64;
    loop {
        let got = fill(r, &mut chunk)?;
        if got == 0 {
            break;
        }
        window.extend_from_slice(&chunk[..got]);
        if window.len() > 2 * n + CHUNK {
            let cut = window.len() - n;
            window.drain(..cut);
            dropped += cut as u64;
        }
        if dropped + (window.len().saturating_sub(n)) as u64 > before {
            return Ok(Tail::Long);
        }
    }
    if window.len() < n {
        return Ok(Tail::Short(window.len() as u64));
    }
    Ok(Tail::Found(window.split_off(window.len() - n)))
}

/// Writes `vol` as an NRRD file with attached raw little-endian f32 samples.
pub fn write_nrrd(path: &Path, vol: &Volume) -> Result<()> {
    write_nrrd_with(path, vol, Encoding::Raw)
}

/// Writes `vol` as an NRRD file with attached f32 samples in `encoding`, its geometry as
/// `space directions` and `space origin` (a right-handed 3D space, as the world is).
pub fn write_nrrd_with(path: &Path, vol: &Volume, encoding: Encoding) -> Result<()> {
    let nodes = vol.dims.x as u64 * vol.dims.y as u64 * vol.dims.z as u64;
    if vol.data.len() as u64 != nodes {
        return Err(Error::Usage(format!(
            "{}: the volume has {} samples for dims {:?}",
            path.display(),
            vol.data.len(),
            vol.dims.to_array()
        )));
    }
    write_samples_with(
        path,
        (vol.dims, &vol.frame),
        encoding,
        "isocast volume",
        &mut |w| write_samples(w, &vol.data),
    )
}

/// Writes an NRRD header for f32 samples on `(dims, frame)`, then lets `samples`
/// write the `dims` product of little-endian f32 values, x fastest, through the encoder, so a
/// caller can stream a volume it never holds whole.
pub fn write_samples_with(
    path: &Path,
    (dims, frame): (glam::UVec3, &Frame),
    encoding: Encoding,
    comment: &str,
    samples: &mut dyn FnMut(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let (s, o) = (frame.spacing, frame.origin);
    if !(s.is_finite() && s.min_element() > 0.0 && o.is_finite()) {
        return Err(Error::Usage(format!(
            "{}: spacing {:?} and origin {:?} must be finite, the spacing positive",
            path.display(),
            s.to_array(),
            o.to_array()
        )));
    }
    let m = frame.matrix();
    let dir = |v: DVec3| format!("({},{},{})", v.x, v.y, v.z);
    let header = format!(
        "NRRD0004\n# {comment}\ntype: float\ndimension: 3\nspace: 3D-right-handed\n\
         sizes: {} {} {}\nspace directions: {} {} {}\n\
         space origin: ({},{},{})\nkinds: domain domain domain\nendian: little\n\
         encoding: {}\n\n",
        dims.x,
        dims.y,
        dims.z,
        dir(m.x_axis),
        dir(m.y_axis),
        dir(m.z_axis),
        o.x,
        o.y,
        o.z,
        match encoding {
            Encoding::Raw => "raw",
            Encoding::Gzip => "gzip",
            Encoding::Bzip2 => "bzip2",
        }
    );
    let io = |e| Error::io(path, e);
    let mut w = BufWriter::new(File::create(path).map_err(io)?);
    w.write_all(header.as_bytes()).map_err(io)?;
    match encoding {
        Encoding::Raw => samples(&mut w).map_err(io)?,
        Encoding::Gzip => {
            let mut z = GzEncoder::new(&mut w, Compression::default());
            samples(&mut z).map_err(io)?;
            z.finish().map_err(io)?;
        }
        Encoding::Bzip2 => {
            let mut z = BzEncoder::new(&mut w, bzip2::Compression::default());
            samples(&mut z).map_err(io)?;
            z.finish().map_err(io)?;
        }
    }
    w.flush().map_err(io)
}

fn write_samples(w: &mut dyn Write, data: &[f32]) -> std::io::Result<()> {
    let mut buf = Vec::with_capacity(CHUNK);
    for chunk in data.chunks(CHUNK / 4) {
        buf.clear();
        buf.extend(chunk.iter().flat_map(|v| v.to_le_bytes()));
        w.write_all(&buf)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn printf_expands_one_integer_conversion() {
        assert_eq!(printf("s%03d.raw", 7).unwrap(), "s007.raw");
        assert_eq!(printf("s%3d", 7).unwrap(), "s  7");
        assert_eq!(printf("%d%%", -2).unwrap(), "-2%");
        assert_eq!(printf("a%ub", 12).unwrap(), "a12b");
        assert!(printf("plain.raw", 1).is_err(), "no conversion");
        assert!(printf("%d_%d", 1).is_err(), "two conversions");
        assert!(printf("%s", 1).is_err(), "not an integer conversion");
        assert!(printf("%9999d", 1).is_err(), "absurd width");
    }

    #[test]
    fn vectors_parse_and_refuse() {
        let v = vectors("none (1, 0,0)  (0,2.5,0)(0,0,1e-3)").unwrap();
        assert_eq!(v.len(), 4);
        assert_eq!(v[0], None);
        assert_eq!(v[2], Some(DVec3::new(0.0, 2.5, 0.0)));
        assert!(vectors("(1,0)").is_err());
        assert!(vectors("(1,0,0").is_err());
        assert!(vectors("(1,nan,0)").is_err());
        assert!(vectors("up").is_err());
    }
}
