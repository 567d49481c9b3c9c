//! NIfTI-1 and NIfTI-2 volumes (`.nii`, and `.nii.gz` or any gzip-compressed `.nii`; or the
//! two-file form, a `.hdr` header with its samples in the `.img` beside it, either of them
//! gzip-compressed), the neuroimaging standard. The `nifti` crate parses a NIfTI-1 header (either byte order); a
//! NIfTI-2 header (the same fields widened to 64 bits, 540 bytes) is read here by hand. Both
//! become one [`Header`] of the wider types, and the samples go through the chunked decoder of
//! the other header formats (`decode`), straight into the output. This module checks what the
//! header asks for before anything is allocated, applies `scl_slope`/`scl_inter`, and turns
//! the file's index-to-world frame into isocast's: the `sform` if its code is set, else the
//! `qform` (quaternion, `qfac`, offsets), else the voxel sizes alone. A frame whose axes run
//! along the world axes in any order and either way (RAS and LPS scans) is reordered on load
//! by `orient`; a rotated (oblique) one is kept.
//!
//! Read: 3D scalar data (or 4D with one volume), every integer type, float and double.
//! Refused with a message: a header whose magic is not its form's (a pair's header in a `.nii`
//! file, or the reverse), a `.hdr` without its `.img`, complex and colour data, several volumes, fewer than 2 nodes on an axis, a volume over the memory budget
//! (checked on the header, before the data is read), a degenerate frame, non-finite samples.
//! The extensions between header and data are skipped unread.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use flate2::read::GzDecoder;
use glam::DVec3;
use nifti::NiftiHeader;

use super::Volume;
use super::decode::{Sample, Samples, ends_here, stream as stream_into};
use super::orient::{FileFrame, reorient};
use super::volume::{check_dims, regular_file};
use crate::error::{Error, Result};

/// The size of a NIfTI-1 header.
const HEADER_1: i32 = 348;
/// The size of a NIfTI-2 header.
const HEADER_2: i32 = 540;
/// Most bytes of extensions skipped between the header and the data.
const MAX_EXTENSIONS: u64 = 64 << 20;

/// What isocast reads of a header of either version, widened to NIfTI-2's types.
struct Header {
    /// Bytes of the header (348 or 540): where the extensions start.
    size: u64,
    big_endian: bool,
    /// `dim[1..=dim[0]]`, checked: 1 to 7 axes, each at least 1 node.
    dim: Vec<i64>,
    datatype: i16,
    bitpix: i16,
    pixdim: [f64; 8],
    vox_offset: f64,
    scl_slope: f64,
    scl_inter: f64,
    qform_code: i32,
    sform_code: i32,
    /// quatern b, c, d.
    quatern: [f64; 3],
    qoffset: [f64; 3],
    srow: [[f64; 4]; 3],
}

/// Whether `path` names the header of a `.hdr`/`.img` pair (`.hdr` or `.hdr.gz`).
pub fn is_pair_header(path: &Path) -> bool {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .map(str::to_ascii_lowercase);
    name.is_some_and(|n| n.ends_with(".hdr") || n.ends_with(".hdr.gz"))
}

/// The `.img` (or `.img.gz`) beside the pair's header `hdr`, with the case of its extension.
fn image_file(hdr: &Path) -> Option<std::path::PathBuf> {
    let name = hdr.file_name()?.to_str()?;
    // The suffixes are ASCII, so the lower-case name has the same byte lengths.
    let gz = name.to_ascii_lowercase().ends_with(".gz");
    let stem = &name[..name.len() - if gz { 7 } else { 4 }];
    ["img", "IMG"]
        .iter()
        .flat_map(|e| [format!("{stem}.{e}"), format!("{stem}.{e}.gz")])
        .map(|n| hdr.with_file_name(n))
        .find(|p| p.is_file())
}

/// A file opened for reading, through gzip where its first bytes say so; and whether they did.
fn open(path: &Path, what: &str) -> Result<(Box<dyn Read>, bool)> {
    // A directory or a device (which could block or never end) is refused before it is opened.
    regular_file(path, what)?;
    let mut file = BufReader::new(File::open(path).map_err(|e| Error::io(path, e))?);
    let gz = std::io::BufRead::fill_buf(&mut file)
        .map_err(|e| Error::io(path, e))?
        .starts_with(&[0x1f, 0x8b]);
    let stream: Box<dyn Read> = if gz {
        Box::new(GzDecoder::new(file))
    } else {
        Box::new(file)
    };
    Ok((stream, gz))
}

pub fn read_nifti(path: &Path, max_bytes: u64) -> Result<Volume> {
    let bad = |msg: String| Error::Usage(format!("{}: {msg}", path.display()));
    let pair = is_pair_header(path);
    let (mut stream, gz) = open(
        path,
        if pair {
            "a NIfTI header"
        } else {
            "a NIfTI file"
        },
    )?;

    // The first four bytes say which version, in either byte order.
    let mut size = [0u8; 4];
    stream
        .read_exact(&mut size)
        .map_err(|_| bad("is shorter than a NIfTI header".into()))?;
    let sizeof_hdr = [i32::from_le_bytes(size), i32::from_be_bytes(size)];
    let h = if sizeof_hdr.contains(&HEADER_2) {
        let mut b = [0u8; HEADER_2 as usize];
        b[..4].copy_from_slice(&size);
        stream
            .read_exact(&mut b[4..])
            .map_err(|_| bad("is shorter than a NIfTI-2 header (540 bytes)".into()))?;
        header_2(&b, sizeof_hdr[1] == HEADER_2, pair).map_err(bad)?
    } else if sizeof_hdr.contains(&HEADER_1) {
        let h = NiftiHeader::from_reader(size.as_slice().chain(&mut stream))
            .map_err(|e| bad(format!("bad NIfTI-1 header: {e}")))?;
        header_1(&h, pair).map_err(bad)?
    } else {
        return Err(bad(format!(
            "is not a NIfTI file (its header size field is {}; NIfTI-1 has 348, NIfTI-2 540)",
            sizeof_hdr[0]
        )));
    };

    // What the data is, checked before any of it is read.
    let dim = &h.dim;
    let spatial = match dim[..] {
        [x, y, z] | [x, y, z, 1] => [x, y, z].map(|n| n as u64),
        _ => {
            return Err(bad(format!(
                "has dims {dim:?}; a 3D volume (or 4D with one volume) is read"
            )));
        }
    };
    let (dims, count) = check_dims(spatial, max_bytes).map_err(bad)?;
    let (sample, datatype) = sample_type(h.datatype).map_err(bad)?;
    let bytes = sample.bytes();
    if i64::from(h.bitpix) != 8 * bytes as i64 {
        return Err(bad(format!(
            "bitpix {} does not match datatype {datatype} ({} bits)",
            h.bitpix,
            8 * bytes
        )));
    }
    let frame = frame(&h).map_err(bad)?;

    // The samples: in a pair, `vox_offset` bytes into the `.img`; in a `.nii` file, after the
    // header and the extensions (if any) between it and `vox_offset`, skipped unread.
    let (mut stream, gz, data_path, start, least) = if pair {
        let img = image_file(path).ok_or_else(|| {
            bad("is the header of a .hdr/.img pair, but no .img (or .img.gz) is beside it".into())
        })?;
        let (img_stream, img_gz) = open(&img, "a NIfTI image")?;
        (img_stream, img_gz, img, 0, 0)
    } else {
        (stream, gz, path.to_path_buf(), h.size, h.size + 4)
    };
    let bad = |msg: String| Error::Usage(format!("{}: {msg}", data_path.display()));
    let corrupt = |e: std::io::Error| {
        if gz {
            bad(format!("bad or truncated gzip data: {e}"))
        } else {
            bad(format!("cannot be read: {e}"))
        }
    };
    let offset = h.vox_offset;
    if !(offset.is_finite() && offset >= least as f64 && offset.fract() == 0.0) {
        return Err(bad(format!(
            "vox_offset {offset}: expected a whole number of bytes, at least {least}"
        )));
    }
    let skip = offset as u64 - start;
    if skip > MAX_EXTENSIONS {
        return Err(bad(format!(
            "vox_offset {offset}: more than {} MiB {}before the data",
            MAX_EXTENSIONS >> 20,
            if pair { "" } else { "of extensions " }
        )));
    }
    let passed =
        std::io::copy(&mut (&mut stream).take(skip), &mut std::io::sink()).map_err(corrupt)?;
    if passed < skip {
        return Err(bad(format!(
            "ends before its data, at byte {} of vox_offset {offset} (truncated)",
            start + passed
        )));
    }
    // Decoded a chunk at a time straight into the output, as the other header formats are.
    let mut out = Samples {
        sample,
        big_endian: h.big_endian,
        count,
        data: Vec::new(),
    };
    let want = count as u64 * bytes as u64;
    stream_into(&mut stream, want, &mut out)
        .map_err(corrupt)?
        .map_err(|got| {
            bad(format!(
                "has {got} bytes of data, fewer than the {want} that dims {spatial:?} of {datatype} need (truncated)"
            ))
        })?;
    if gz {
        // Reading on to the stream's end checks its checksum; surplus data is refused.
        if !ends_here(&mut stream).map_err(corrupt)? {
            return Err(bad(format!(
                "the gzip stream holds more than the data that dims {spatial:?} of {datatype} need"
            )));
        }
    }
    let mut data = out.data;
    debug_assert_eq!(data.len(), count);
    // NIfTI: a zero slope means the samples are stored unscaled. Applied in f32, the samples'
    // type (NIfTI-1 stores the two in f32; NIfTI-2's f64 ones are rounded to it).
    let (slope, inter) = (h.scl_slope as f32, h.scl_inter as f32);
    if slope != 0.0 && slope.is_finite() && inter.is_finite() && (slope, inter) != (1.0, 0.0) {
        for v in &mut data {
            *v = *v * slope + inter;
        }
    }
    reorient(dims, data, &frame).map_err(bad)
}

/// The stored type of a `datatype` code, with the type's name, or why it is not read.
fn sample_type(code: i16) -> std::result::Result<(Sample, &'static str), String> {
    Ok(match code {
        2 => (Sample::U8, "Uint8"),
        256 => (Sample::I8, "Int8"),
        512 => (Sample::U16, "Uint16"),
        4 => (Sample::I16, "Int16"),
        768 => (Sample::U32, "Uint32"),
        8 => (Sample::I32, "Int32"),
        1280 => (Sample::U64, "Uint64"),
        1024 => (Sample::I64, "Int64"),
        16 => (Sample::F32, "Float32"),
        64 => (Sample::F64, "Float64"),
        _ => {
            let name = match code {
                1 => "Binary",
                32 => "Complex64",
                128 => "Rgb24",
                1536 => "Float128",
                1792 => "Complex128",
                2048 => "Complex256",
                2304 => "Rgba32",
                _ => return Err(format!("datatype {code}: not a NIfTI data type")),
            };
            return Err(format!(
                "holds {name} samples; scalar integers, float and double are read"
            ));
        }
    })
}

/// Checks a header's magic against its file's form: `single` is a `.nii` file's (its first
/// three bytes name the version, as the message says), `pair` that of a `.hdr`/`.img` pair;
/// `in_pair` says which form the file's name gives.
fn check_magic(
    magic: &[u8],
    (single, pair): (&[u8], &[u8]),
    in_pair: bool,
    version: &str,
) -> std::result::Result<(), String> {
    let (want, form) = if in_pair {
        (pair, ".hdr/.img pair's header")
    } else {
        (single, ".nii file")
    };
    if magic == want {
        Ok(())
    } else if magic == pair {
        Err("is the header of a .hdr/.img pair: name it .hdr, with its samples in the .img beside it".into())
    } else if magic == single {
        Err("is a single .nii file (its samples follow the header), not the header of a .hdr/.img pair".into())
    } else {
        Err(format!(
            "has the magic {:?}, expected {:?} (a {version} {form})",
            String::from_utf8_lossy(&magic[..3]),
            String::from_utf8_lossy(&want[..3])
        ))
    }
}

/// The NIfTI-1 header the crate parsed, checked for a `.nii` file.
fn header_1(h: &NiftiHeader, pair: bool) -> std::result::Result<Header, String> {
    check_magic(&h.magic, (b"n+1\0", b"ni1\0"), pair, "NIfTI-1")?;
    let dim = h.dim().map_err(|e| format!("dim: {e}"))?;
    let f = |v: f32| f64::from(v);
    Ok(Header {
        size: HEADER_1 as u64,
        big_endian: h.endianness == nifti::Endianness::Big,
        dim: dim.iter().map(|&n| i64::from(n)).collect(),
        datatype: h.datatype,
        bitpix: h.bitpix,
        pixdim: h.pixdim.map(f),
        vox_offset: f(h.vox_offset),
        scl_slope: f(h.scl_slope),
        scl_inter: f(h.scl_inter),
        qform_code: i32::from(h.qform_code),
        sform_code: i32::from(h.sform_code),
        quatern: [h.quatern_b, h.quatern_c, h.quatern_d].map(f),
        qoffset: [h.quatern_x, h.quatern_y, h.quatern_z].map(f),
        srow: [h.srow_x, h.srow_y, h.srow_z].map(|r| r.map(f)),
    })
}

/// A NIfTI-2 header (`nifti2.h`: the NIfTI-1 fields widened to 64 bits and reordered), read
/// by hand from its 540 bytes.
fn header_2(
    b: &[u8; HEADER_2 as usize],
    big: bool,
    pair: bool,
) -> std::result::Result<Header, String> {
    let bytes = |at: usize| -> [u8; 8] { b[at..at + 8].try_into().expect("8 bytes") };
    let i64_at = |at: usize| {
        if big {
            i64::from_be_bytes(bytes(at))
        } else {
            i64::from_le_bytes(bytes(at))
        }
    };
    let f64_at = |at: usize| {
        if big {
            f64::from_be_bytes(bytes(at))
        } else {
            f64::from_le_bytes(bytes(at))
        }
    };
    let i32_at = |at: usize| {
        let v: [u8; 4] = b[at..at + 4].try_into().expect("4 bytes");
        if big {
            i32::from_be_bytes(v)
        } else {
            i32::from_le_bytes(v)
        }
    };
    let i16_at = |at: usize| {
        let v = [b[at], b[at + 1]];
        if big {
            i16::from_be_bytes(v)
        } else {
            i16::from_le_bytes(v)
        }
    };
    let magic: (&[u8], &[u8]) = (b"n+2\0\r\n\x1a\n", b"ni2\0\r\n\x1a\n");
    check_magic(&b[4..12], magic, pair, "NIfTI-2")?;
    let all: [i64; 8] = std::array::from_fn(|i| i64_at(16 + 8 * i));
    let n = all[0];
    if !(1..=7).contains(&n) {
        return Err(format!("dim: {n} axes (dim[0]); NIfTI has 1 to 7"));
    }
    let dim = all[1..=n as usize].to_vec();
    if let Some(d) = dim.iter().find(|&&d| d < 1) {
        return Err(format!("dim: {dim:?}: an axis of {d} nodes"));
    }
    let vox = i64_at(168);
    Ok(Header {
        size: HEADER_2 as u64,
        big_endian: big,
        dim,
        datatype: i16_at(12),
        bitpix: i16_at(14),
        pixdim: std::array::from_fn(|i| f64_at(104 + 8 * i)),
        // A whole number, checked as NIfTI-1's is; beyond 2^53 it is refused as not whole.
        vox_offset: vox as f64,
        scl_slope: f64_at(176),
        scl_inter: f64_at(184),
        qform_code: i32_at(344),
        sform_code: i32_at(348),
        quatern: std::array::from_fn(|i| f64_at(352 + 8 * i)),
        qoffset: std::array::from_fn(|i| f64_at(376 + 8 * i)),
        srow: std::array::from_fn(|r| std::array::from_fn(|c| f64_at(400 + 32 * r + 8 * c))),
    })
}

/// The file's index-to-world frame ("methods" 3, 2 and 1 of NIfTI, in that order).
fn frame(h: &Header) -> std::result::Result<FileFrame, String> {
    let frame = if h.sform_code > 0 {
        let [x, y, z] = h.srow;
        FileFrame {
            origin: DVec3::new(x[3], y[3], z[3]),
            axes: [0, 1, 2].map(|i| DVec3::new(x[i], y[i], z[i])),
        }
    } else if h.qform_code > 0 {
        let [b, c, d] = h.quatern;
        // The quaternion's real part, from its unit length (NIfTI-1's nifti1.h).
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let rows = [
            [
                a * a + b * b - c * c - d * d,
                2.0 * (b * c - a * d),
                2.0 * (b * d + a * c),
            ],
            [
                2.0 * (b * c + a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d - a * b),
            ],
            [
                2.0 * (b * d - a * c),
                2.0 * (c * d + a * b),
                a * a + d * d - c * c - b * b,
            ],
        ];
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        let scale = [h.pixdim[1], h.pixdim[2], h.pixdim[3] * qfac];
        FileFrame {
            origin: DVec3::from_array(h.qoffset),
            axes: [0, 1, 2].map(|i| DVec3::new(rows[0][i], rows[1][i], rows[2][i]) * scale[i]),
        }
    } else {
        let step = [h.pixdim[1], h.pixdim[2], h.pixdim[3]].map(f64::abs);
        FileFrame::aligned(DVec3::ZERO, DVec3::from_array(step))
    };
    if !(frame.origin.is_finite() && frame.axes.iter().all(|a| a.is_finite())) {
        return Err("its frame (sform, qform or pixdim) holds a non-finite number".into());
    }
    Ok(frame)
}
