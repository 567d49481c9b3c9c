//! MetaImage volumes (ITK's MetaIO format: `.mha` with the data after the header in the same
//! file, `.mhd` with the data in the file `ElementDataFile` names): the reader turns one into a
//! [`Volume`] with the file's own geometry, the writer stores one as f32.
//!
//! What is read: `Key = Value` header lines (keys case-sensitive, as ITK writes them; keys the
//! reader has no use for, such as `Comment`, `Modality` or `ITK_InputFilterName`, are passed
//! over), `ObjectType = Image`, `NDims = 3` (or 4 with a last `DimSize` of 1), one channel, the
//! element types `MET_CHAR` to `MET_ULONG_LONG`, `MET_FLOAT` and `MET_DOUBLE` (converted to
//! f32), binary data in either byte order (`BinaryDataByteOrderMSB`, `ElementByteOrderMSB`),
//! raw or zlib (or gzip) compressed (`CompressedData`, `CompressedDataSize` optional),
//! `HeaderSize` (`-1`: the data is the last bytes of the file), `ElementDataFile = LOCAL` or
//! one file relative to the header, and the geometry from `ElementSpacing` (else
//! `ElementSize`), `Offset` (or `Position`, `Origin`) and `TransformMatrix` (or `Rotation`,
//! `Orientation`): axes that run along the world axes in any order and either way are reordered
//! on load by `orient`, a rotated or sheared frame is kept. The coordinates are taken as the world's as they are (ITK's are LPS;
//! nothing is converted), as the NRRD reader does.
//!
//! What is refused: ASCII data (`BinaryData = False`), other dimensions, several channels,
//! other element types, lists and patterns of slice files, degenerate frames, a key
//! given twice (or two of its aliases that disagree), non-finite samples, and data longer or
//! shorter than `DimSize` needs.
//!
//! Invariants: the sample count and the memory it needs are checked against the budget, and
//! the frame is checked, before anything is allocated; the samples are decoded in fixed-size
//! chunks straight into the output, so a zlib stream that inflates to more than `DimSize`
//! says is refused after one extra chunk, never held; raw data must have exactly the bytes
//! `DimSize` needs.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use flate2::Compression;
use flate2::read::{GzDecoder, ZlibDecoder};
use flate2::write::ZlibEncoder;
use glam::DVec3;

use super::Volume;
use super::decode::{
    HeaderKeys, HeaderLines, Line, Sample, Samples, clip, data_part, decompress, sizes, stream,
    three_or_four,
};
use super::orient::{self, FileFrame, reorient};
use super::volume::check_dims;
use crate::error::{Error, Result};

/// The element types read, by their MetaIO names.
const TYPES: &str = "MET_CHAR, MET_UCHAR, MET_SHORT, MET_USHORT, MET_INT, MET_UINT, MET_LONG, \
                     MET_ULONG, MET_LONG_LONG, MET_ULONG_LONG, MET_FLOAT, MET_DOUBLE";

/// MetaIO's sizes (metaTypes.h): `MET_LONG` and `MET_ULONG` are 32-bit, `MET_LONG_LONG`
/// and `MET_ULONG_LONG` 64-bit, whatever the machine's `long` is.
fn parse_type(s: &str) -> Option<Sample> {
    Some(match s {
        "MET_CHAR" => Sample::I8,
        "MET_UCHAR" => Sample::U8,
        "MET_SHORT" => Sample::I16,
        "MET_USHORT" => Sample::U16,
        "MET_INT" | "MET_LONG" => Sample::I32,
        "MET_UINT" | "MET_ULONG" => Sample::U32,
        "MET_LONG_LONG" => Sample::I64,
        "MET_ULONG_LONG" => Sample::U64,
        "MET_FLOAT" => Sample::F32,
        "MET_DOUBLE" => Sample::F64,
        _ => return None,
    })
}

fn type_name(s: Sample) -> &'static str {
    match s {
        Sample::I8 => "MET_CHAR",
        Sample::U8 => "MET_UCHAR",
        Sample::I16 => "MET_SHORT",
        Sample::U16 => "MET_USHORT",
        Sample::I32 => "MET_INT",
        Sample::U32 => "MET_UINT",
        Sample::I64 => "MET_LONG_LONG",
        Sample::U64 => "MET_ULONG_LONG",
        Sample::F32 => "MET_FLOAT",
        Sample::F64 => "MET_DOUBLE",
    }
}

/// The header's lines: values by key with the line they are on, and where the data starts
/// when it follows the header (the byte after the `ElementDataFile` line).
struct Lines<'a> {
    keys: HeaderKeys<'a>,
    data_at: u64,
}

/// Reads `Key = Value` lines up to and including `ElementDataFile`, which ends the header
/// (MetaIO stops there too; for `LOCAL` the data follows that line).
fn read_lines(path: &Path) -> Result<Lines<'_>> {
    let bad = |msg: String| Error::Usage(format!("{}: {msg}", path.display()));
    let mut header = HeaderLines::open(path, "a MetaImage file", "a MetaImage header")?;
    let mut keys = HeaderKeys::new(path, |key| format!("{key} line"));
    loop {
        let Some(Line { n, text, next, .. }) = header.next_line()? else {
            return Err(bad(
                "the header has no ElementDataFile line (the line that ends it)".into(),
            ));
        };
        let Ok(line) = std::str::from_utf8(text) else {
            return Err(bad(format!(
                "line {n} is not text{}",
                if n == 1 {
                    " (not a MetaImage header)"
                } else {
                    ""
                }
            )));
        };
        if line.trim().is_empty() {
            continue;
        }
        let Some((key, value)) = line.split_once('=') else {
            return Err(bad(format!(
                "line {n}: expected 'Key = Value', found '{}'{}",
                clip(line),
                if n == 1 {
                    " (not a MetaImage header)"
                } else {
                    ""
                }
            )));
        };
        let (key, value) = (key.trim(), value.trim());
        if key.is_empty() || key.contains(char::is_whitespace) {
            return Err(bad(format!(
                "line {n}: '{}' is not a key (expected 'Key = Value')",
                clip(key)
            )));
        }
        keys.insert(n, key, value)?;
        if key == "ElementDataFile" {
            return Ok(Lines {
                keys,
                data_at: next,
            });
        }
    }
}

/// Where the samples are.
enum DataFile {
    /// In the header's file, after the `ElementDataFile` line.
    Local,
    /// In this file, relative to the header's folder.
    Detached(PathBuf),
}

/// What the header says, checked.
struct Header {
    dims: [u64; 3],
    sample: Sample,
    big_endian: bool,
    compressed: bool,
    /// The compressed stream's length when the header gives it.
    compressed_size: Option<(usize, u64)>,
    /// `HeaderSize` and its line: `-1` takes the data from the end of the file, `n > 0`
    /// starts it at byte `n` of the data file.
    header_size: Option<(usize, i64)>,
    frame: FileFrame,
    data: DataFile,
}

impl Header {
    fn parse(path: &Path, lines: &Lines) -> Result<Header> {
        let keys = &lines.keys;
        let boolean = |key: &str| -> Result<Option<(usize, bool)>> {
            let Some((l, v)) = keys.get(key) else {
                return Ok(None);
            };
            match v.to_ascii_lowercase().as_str() {
                "true" | "1" => Ok(Some((l, true))),
                "false" | "0" => Ok(Some((l, false))),
                _ => Err(keys.bad(
                    l,
                    key,
                    format!("expected True or False, found '{}'", clip(v)),
                )),
            }
        };
        let numbers = |l: usize, key: &str, v: &str, n: usize| -> Result<Vec<f64>> {
            let x: Vec<f64> = v
                .split_whitespace()
                .map(|t| t.parse::<f64>().ok().filter(|x| x.is_finite()))
                .collect::<Option<_>>()
                .ok_or_else(|| keys.bad(l, key, format!("'{}' are not finite numbers", clip(v))))?;
            if x.len() != n {
                return Err(keys.bad(l, key, format!("{} numbers, but NDims needs {n}", x.len())));
            }
            Ok(x)
        };
        // Keys MetaIO reads as one: any of them may be given, but two that disagree are refused.
        let aliased = |names: &[&str], n: usize| -> Result<Option<(usize, Vec<f64>)>> {
            let mut found: Option<(usize, &str, Vec<f64>)> = None;
            for &name in names {
                let Some((l, v)) = keys.get(name) else {
                    continue;
                };
                let x = numbers(l, name, v, n)?;
                match &found {
                    Some((fl, fname, fx)) if *fx != x => {
                        return Err(keys.bad(
                            l,
                            name,
                            format!("differs from {fname} on line {fl}, which it stands for"),
                        ));
                    }
                    Some(_) => {}
                    None => found = Some((l, name, x)),
                }
            }
            Ok(found.map(|(l, _, x)| (l, x)))
        };

        keys.only(
            "ObjectType",
            "Image",
            "only images are read (ObjectType = Image)",
        )?;

        let (l, v) = keys.need("NDims")?;
        let ndims = three_or_four(v, "NDims = 3, or 4 with a last DimSize of 1")
            .map_err(|m| keys.bad(l, "NDims", m))?;

        let (l, v) = keys.need("DimSize")?;
        let sizes =
            sizes(v, ndims, &format!("NDims = {ndims}")).map_err(|m| keys.bad(l, "DimSize", m))?;
        if ndims == 4 && sizes[3] != 1 {
            return Err(keys.bad(
                l,
                "DimSize",
                format!("{sizes:?}: a 4D image is read only when its last axis has size 1"),
            ));
        }
        let dims = [sizes[0], sizes[1], sizes[2]];

        keys.only(
            "ElementNumberOfChannels",
            "1",
            "only images of one channel are read",
        )?;

        let (l, v) = keys.need("ElementType")?;
        let sample = parse_type(v).ok_or_else(|| {
            keys.bad(
                l,
                "ElementType",
                format!("'{}' is not read ({TYPES} are)", clip(v)),
            )
        })?;

        if let Some((l, false)) = boolean("BinaryData")? {
            return Err(keys.bad(
                l,
                "BinaryData",
                "ASCII data is not read (BinaryData = True is)".into(),
            ));
        }

        // ITK writes BinaryDataByteOrderMSB; ElementByteOrderMSB is the older name. Without
        // either, MetaIO takes the writing machine's order, little-endian on every machine ITK
        // commonly runs on.
        let big_endian = match (
            boolean("BinaryDataByteOrderMSB")?,
            boolean("ElementByteOrderMSB")?,
        ) {
            (Some((_, a)), Some((l, b))) if a != b => {
                return Err(keys.bad(
                    l,
                    "ElementByteOrderMSB",
                    "disagrees with BinaryDataByteOrderMSB".into(),
                ));
            }
            (Some((_, a)), _) | (None, Some((_, a))) => a,
            (None, None) => false,
        };

        let compressed = boolean("CompressedData")?.is_some_and(|(_, c)| c);
        let compressed_size = match keys.get("CompressedDataSize") {
            Some((l, v)) if compressed => Some((
                l,
                v.parse::<u64>().ok().filter(|&n| n > 0).ok_or_else(|| {
                    keys.bad(
                        l,
                        "CompressedDataSize",
                        format!("'{}' is not a positive whole number", clip(v)),
                    )
                })?,
            )),
            // MetaIO uses it only to read compressed data.
            _ => None,
        };

        let header_size = match keys.get("HeaderSize") {
            None => None,
            Some((l, v)) => {
                let n = v.parse::<i64>().ok().filter(|&n| n >= -1).ok_or_else(|| {
                    keys.bad(
                        l,
                        "HeaderSize",
                        format!("'{}' is not a whole number >= -1", clip(v)),
                    )
                })?;
                if n == -1 && compressed {
                    // The end of the file says nothing about where a compressed stream starts.
                    return Err(keys.bad(
                        l,
                        "HeaderSize",
                        "-1 (data at the end of the file) is read only for uncompressed data"
                            .into(),
                    ));
                }
                Some((l, n))
            }
        };

        let spacing = match aliased(&["ElementSpacing"], ndims)? {
            Some(s) => Some((s, "ElementSpacing")),
            None => aliased(&["ElementSize"], ndims)?.map(|s| (s, "ElementSize")),
        };
        let spacing = match spacing {
            None => DVec3::ONE,
            Some(((l, s), key)) => {
                for (a, &x) in s.iter().take(3).enumerate() {
                    if x <= 0.0 {
                        return Err(keys.bad(
                            l,
                            key,
                            format!("axis {a} has spacing {x}; expected a positive number"),
                        ));
                    }
                }
                DVec3::new(s[0], s[1], s[2])
            }
        };

        let origin = match aliased(&["Offset", "Position", "Origin"], ndims)? {
            None => DVec3::ZERO,
            Some((_, o)) => DVec3::new(o[0], o[1], o[2]),
        };

        // MetaIO stores the direction of index axis i as the i-th run of NDims numbers:
        // ITK's MetaImageIO::ReadImageInformation passes TransformMatrix[i * NDims + j],
        // j = 0..NDims, to SetDirection(i, ...), the direction of axis i. (ITK's Direction
        // matrix has those directions as its columns, so the file holds it column by column.)
        let names = ["TransformMatrix", "Rotation", "Orientation"];
        let mut axes = [DVec3::X, DVec3::Y, DVec3::Z];
        if let Some((l, m)) = aliased(&names, ndims * ndims)? {
            for (a, axis) in axes.iter_mut().enumerate() {
                let row = &m[a * ndims..(a + 1) * ndims];
                if ndims == 4 && row[3] != 0.0 {
                    return Err(keys.bad(
                        l,
                        "TransformMatrix",
                        format!(
                            "index axis {a} steps along the fourth world axis; rotated frames are not read"
                        ),
                    ));
                }
                *axis = DVec3::new(row[0], row[1], row[2]);
            }
        }
        for (a, axis) in axes.iter_mut().enumerate() {
            *axis *= spacing[a];
        }
        let frame = FileFrame { origin, axes };
        // Flipped and permuted axes are reordered once the samples are read; a degenerate
        // frame is refused here, before any data is read.
        if let Err(m) = orient::check(&frame) {
            let (l, key) = names
                .iter()
                .find_map(|&k| keys.get(k).map(|(l, _)| (l, k)))
                .or_else(|| {
                    keys.get("ElementSpacing")
                        .map(|(l, _)| (l, "ElementSpacing"))
                })
                .unwrap_or((0, "TransformMatrix"));
            return Err(keys.bad(l, key, m));
        }

        let (l, v) = keys.need("ElementDataFile")?;
        let data = match v {
            "LOCAL" | "Local" | "local" => DataFile::Local,
            "" => return Err(keys.bad(l, "ElementDataFile", "names no file".into())),
            _ if v.split_whitespace().next() == Some("LIST") => {
                return Err(keys.bad(
                    l,
                    "ElementDataFile",
                    "LIST (one file per slice) is not read; LOCAL or one data file is".into(),
                ));
            }
            _ if v.contains('%') => {
                return Err(keys.bad(
                    l,
                    "ElementDataFile",
                    format!(
                        "'{}': file name patterns (one file per slice) are not read; LOCAL or one data file is",
                        clip(v)
                    ),
                ));
            }
            _ => DataFile::Detached(path.parent().unwrap_or(Path::new(".")).join(v)),
        };

        Ok(Header {
            dims,
            sample,
            big_endian,
            compressed,
            compressed_size,
            header_size,
            frame,
            data,
        })
    }
}

/// Reads a `.mha` or `.mhd` file. `max_bytes` bounds the f32 samples that may be allocated.
pub fn read_metaimage(path: &Path, max_bytes: u64) -> Result<Volume> {
    let bad = |msg: String| Error::Usage(format!("{}: {msg}", path.display()));
    let lines = read_lines(path)?;
    let h = Header::parse(path, &lines)?;
    let (dims, count) = check_dims(h.dims, max_bytes).map_err(bad)?;
    let (part, start) = match &h.data {
        DataFile::Local => (path.to_path_buf(), lines.data_at),
        DataFile::Detached(f) => (f.clone(), 0),
    };
    let mut out = Samples {
        sample: h.sample,
        big_endian: h.big_endian,
        count,
        data: Vec::new(),
    };
    read_data(path, &part, start, &h, &mut out)?;
    debug_assert_eq!(out.data.len(), count);
    reorient(dims, out.data, &h.frame).map_err(bad)
}

/// Reads the samples from `part`, whose data starts at byte `start` unless `HeaderSize` says
/// otherwise.
fn read_data(header: &Path, part: &Path, start: u64, h: &Header, out: &mut Samples) -> Result<()> {
    let (name, len) = data_part(header, part)?;
    let bad = |msg: String| Error::Usage(format!("{name}: {msg}"));
    let io = |e: std::io::Error| Error::Usage(format!("{name}: {e}"));
    let want = out.count as u64 * h.sample.bytes() as u64;
    let need = || format!("DimSize {:?} of {}", h.dims, type_name(h.sample));
    // MetaIO seeks to HeaderSize from the start of the data file, the header's own file
    // included (for LOCAL data that skips the header too).
    let begin = match h.header_size {
        None | Some((_, 0)) => start,
        Some((_, -1)) => {
            if len < start || len - start < want {
                return Err(bad(format!(
                    "has {} bytes of data, fewer than the {want} that {} needs (truncated)",
                    len.saturating_sub(start),
                    need()
                )));
            }
            len - want
        }
        Some((l, n)) => {
            let n = n as u64;
            if n < start {
                return Err(Error::Usage(format!(
                    "{}: line {l}: HeaderSize: {n} points within the header, which is {start} bytes long",
                    header.display()
                )));
            }
            n
        }
    };
    let have = len.saturating_sub(begin);
    let mut file = BufReader::new(File::open(part).map_err(io)?);
    file.seek(SeekFrom::Start(begin.min(len))).map_err(io)?;
    if !h.compressed {
        if have < want {
            return Err(bad(format!(
                "has {have} bytes of data, fewer than the {want} that {} needs (truncated)",
                need()
            )));
        }
        if have > want {
            return Err(bad(format!(
                "has {have} bytes of data, but {} needs exactly {want}",
                need()
            )));
        }
        return stream(&mut file, want, out).map_err(io)?.map_err(|got| {
            bad(format!(
                "ends after {got} of {want} bytes of data (truncated)"
            ))
        });
    }
    let limit = match h.compressed_size {
        Some((l, size)) if size > have => {
            return Err(bad(format!(
                "holds {have} bytes of data, fewer than CompressedDataSize = {size} on line {l} (truncated)"
            )));
        }
        Some((_, size)) => size,
        None => have,
    };
    let mut z = file.take(limit);
    // MetaIO inflates with zlib's automatic header detection: a zlib or a gzip stream.
    let gzip = z.fill_buf().map_err(io)?.starts_with(&[0x1f, 0x8b]);
    let needs = format!("DimSize {:?} needs", h.dims);
    if gzip {
        decompress(GzDecoder::new(z), "gzip", 0, want, &needs, out)
    } else {
        decompress(ZlibDecoder::new(z), "zlib", 0, want, &needs, out)
    }
    .map_err(bad)
}

/// The error of an I/O failure on `p`.
fn io(p: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::io(p, e)
}

/// Writes `vol` as MetaImage f32 samples, little-endian, zlib-compressed if `compressed`:
/// a `.mha` path holds header and data, a `.mhd` path gets its data beside it in a file of the
/// same stem ending `.raw` (`.zraw` compressed), as ITK names them. The header is the one ITK
/// writes, so ITK reads the file too (`CompressedDataSize` included, which it needs).
pub fn write_metaimage(path: &Path, vol: &Volume, compressed: bool) -> Result<()> {
    let bad = |msg: String| Error::Usage(format!("{}: {msg}", path.display()));
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let detached = match ext.as_deref() {
        Some("mha") => None,
        Some("mhd") => Some(path.with_extension(if compressed { "zraw" } else { "raw" })),
        _ => return Err(bad("expected a .mha or .mhd file name".into())),
    };
    let (d, s, o) = (vol.dims, vol.frame.spacing, vol.frame.origin);
    if vol.data.len() as u64 != d.x as u64 * d.y as u64 * d.z as u64 {
        return Err(bad(format!(
            "the volume has {} samples for dims {:?}",
            vol.data.len(),
            d.to_array()
        )));
    }
    if !(s.is_finite() && s.min_element() > 0.0 && o.is_finite()) {
        return Err(bad(format!(
            "spacing {:?} and origin {:?} must be finite, the spacing positive",
            s.to_array(),
            o.to_array()
        )));
    }
    let raw: Vec<u8> = vol.data.iter().flat_map(|v| v.to_le_bytes()).collect();
    let data = if compressed {
        let mut z = ZlibEncoder::new(Vec::new(), Compression::default());
        z.write_all(&raw).map_err(io(path))?;
        z.finish().map_err(io(path))?
    } else {
        raw
    };
    let size = if compressed {
        format!("CompressedDataSize = {}\n", data.len())
    } else {
        String::new()
    };
    let file_name = match &detached {
        None => "LOCAL".to_string(),
        Some(f) => f
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| bad("the data file's name is not text".into()))?
            .to_string(),
    };
    // Each index axis's unit direction, one after the other (as ITK's reader takes them).
    let m = vol.frame.matrix();
    let matrix = [m.x_axis / s.x, m.y_axis / s.y, m.z_axis / s.z]
        .iter()
        .flat_map(|a| a.to_array())
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(" ");
    let header = format!(
        "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n\
         CompressedData = {}\n{size}TransformMatrix = {matrix}\nOffset = {} {} {}\n\
         CenterOfRotation = 0 0 0\nElementSpacing = {} {} {}\nDimSize = {} {} {}\n\
         ElementType = MET_FLOAT\nElementDataFile = {file_name}\n",
        if compressed { "True" } else { "False" },
        o.x,
        o.y,
        o.z,
        s.x,
        s.y,
        s.z,
        d.x,
        d.y,
        d.z,
    );
    let mut w = BufWriter::new(File::create(path).map_err(io(path))?);
    w.write_all(header.as_bytes()).map_err(io(path))?;
    match &detached {
        None => w.write_all(&data).map_err(io(path))?,
        Some(f) => std::fs::write(f, &data).map_err(io(f))?,
    }
    w.flush().map_err(io(path))
}
