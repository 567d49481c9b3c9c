//! NIfTI-1 volumes (`.nii`, and `.nii.gz` or any gzip-compressed `.nii`), the neuroimaging
//! standard. The `nifti` crate parses the header (either byte order); the samples go through
//! the chunked decoder of the other header formats (`decode`), straight into the output. This
//! module checks what the header asks for before anything is allocated, applies
//! `scl_slope`/`scl_inter`, and turns the file's index-to-world frame into isocast's: the
//! `sform` if its code is set, else the `qform` (quaternion, `qfac`, offsets), else the voxel
//! sizes alone. A frame whose axes run along the world axes in any order and either way (RAS
//! and LPS scans) is reordered on load by `orient`; a rotated (oblique) one is kept.
//!
//! Read: 3D scalar data (or 4D with one volume), the integer types up to 32 bits, float and
//! double. Refused with a message: NIfTI-2 and the two-file `.hdr`/`.img` form (not read yet),
//! complex and colour data, several volumes, fewer than 2 nodes on an axis, a volume over
//! the memory budget (checked on the header, before the data is read), a degenerate frame,
//! non-finite samples.
//! The extensions between header and data are skipped unread.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use flate2::read::GzDecoder;
use glam::DVec3;
use nifti::{NiftiHeader, NiftiType};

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

pub fn read_nifti(path: &Path, max_bytes: u64) -> Result<Volume> {
    let bad = |msg: String| Error::Usage(format!("{}: {msg}", path.display()));
    // A directory or a device (which could block or never end) is refused before it is opened.
    regular_file(path, "a NIfTI file")?;
    let mut file = BufReader::new(File::open(path).map_err(|e| Error::io(path, e))?);
    let gz = std::io::BufRead::fill_buf(&mut file)
        .map_err(|e| Error::io(path, e))?
        .starts_with(&[0x1f, 0x8b]);
    let mut stream: Box<dyn Read> = if gz {
        Box::new(GzDecoder::new(file))
    } else {
        Box::new(file)
    };
    let corrupt = |e: std::io::Error| {
        if gz {
            bad(format!("bad or truncated gzip data: {e}"))
        } else {
            bad(format!("cannot be read: {e}"))
        }
    };

    // The first four bytes say which version, in either byte order.
    let mut size = [0u8; 4];
    stream
        .read_exact(&mut size)
        .map_err(|_| bad("is shorter than a NIfTI header".into()))?;
    let sizeof_hdr = [i32::from_le_bytes(size), i32::from_be_bytes(size)];
    if sizeof_hdr.contains(&HEADER_2) {
        return Err(bad(
            "is a NIfTI-2 file, which is not read yet (NIfTI-1 is)".into()
        ));
    }
    if !sizeof_hdr.contains(&HEADER_1) {
        return Err(bad(format!(
            "is not a NIfTI file (its header size field is {}, NIfTI-1 has 348)",
            sizeof_hdr[0]
        )));
    }
    let h = NiftiHeader::from_reader(size.as_slice().chain(&mut stream))
        .map_err(|e| bad(format!("bad NIfTI-1 header: {e}")))?;
    match &h.magic {
        b"n+1\0" => {}
        b"ni1\0" => {
            return Err(bad(
                "is the header of a .hdr/.img pair, which is not read yet (a .nii file is)".into(),
            ));
        }
        m => {
            return Err(bad(format!(
                "has the magic {:?}, expected \"n+1\" (a NIfTI-1 .nii file)",
                String::from_utf8_lossy(&m[..3])
            )));
        }
    }

    // What the data is, checked before any of it is read.
    let dim = h.dim().map_err(|e| bad(format!("dim: {e}")))?;
    let spatial = match dim {
        [x, y, z] | [x, y, z, 1] => [*x, *y, *z].map(u64::from),
        _ => {
            return Err(bad(format!(
                "has dims {dim:?}; a 3D volume (or 4D with one volume) is read"
            )));
        }
    };
    let (dims, count) = check_dims(spatial, max_bytes).map_err(bad)?;
    let datatype = h
        .data_type()
        .map_err(|e| bad(format!("datatype {}: {e}", h.datatype)))?;
    let Some(sample) = sample_type(datatype) else {
        return Err(bad(format!(
            "holds {datatype:?} samples; scalar integers up to 32 bits, float and double are read"
        )));
    };
    let bytes = sample.bytes();
    if i64::from(h.bitpix) != 8 * bytes as i64 {
        return Err(bad(format!(
            "bitpix {} does not match datatype {datatype:?} ({} bits)",
            h.bitpix,
            8 * bytes
        )));
    }
    let frame = frame(&h).map_err(bad)?;

    // The extensions (if any) lie between the header and `vox_offset`: skipped.
    let offset = h.vox_offset;
    if !(offset.is_finite() && offset >= 352.0 && offset.fract() == 0.0) {
        return Err(bad(format!(
            "vox_offset {offset}: expected a whole number of bytes, at least 352"
        )));
    }
    let skip = offset as u64 - HEADER_1 as u64;
    if skip > MAX_EXTENSIONS {
        return Err(bad(format!(
            "vox_offset {offset}: more than {} MiB of extensions before the data",
            MAX_EXTENSIONS >> 20
        )));
    }
    let passed =
        std::io::copy(&mut (&mut stream).take(skip), &mut std::io::sink()).map_err(corrupt)?;
    if passed < skip {
        return Err(bad(format!(
            "ends before its data, at byte {} of vox_offset {offset} (truncated)",
            HEADER_1 as u64 + passed
        )));
    }
    // Decoded a chunk at a time straight into the output, as the other header formats are.
    let mut out = Samples {
        sample,
        big_endian: h.endianness == nifti::Endianness::Big,
        count,
        data: Vec::new(),
    };
    let want = count as u64 * bytes as u64;
    stream_into(&mut stream, want, &mut out)
        .map_err(corrupt)?
        .map_err(|got| {
            bad(format!(
                "has {got} bytes of data, fewer than the {want} that dims {spatial:?} of {datatype:?} need (truncated)"
            ))
        })?;
    if gz {
        // Reading on to the stream's end checks its checksum; surplus data is refused.
        if !ends_here(&mut stream).map_err(corrupt)? {
            return Err(bad(format!(
                "the gzip stream holds more than the data that dims {spatial:?} of {datatype:?} need"
            )));
        }
    }
    let mut data = out.data;
    debug_assert_eq!(data.len(), count);
    // NIfTI: a zero slope means the samples are stored unscaled.
    let (slope, inter) = (h.scl_slope, h.scl_inter);
    if slope != 0.0 && slope.is_finite() && inter.is_finite() && (slope, inter) != (1.0, 0.0) {
        for v in &mut data {
            *v = *v * slope + inter;
        }
    }
    reorient(dims, data, &frame).map_err(bad)
}

/// The stored type of the scalar types read.
fn sample_type(t: NiftiType) -> Option<Sample> {
    use NiftiType as T;
    Some(match t {
        T::Uint8 => Sample::U8,
        T::Int8 => Sample::I8,
        T::Uint16 => Sample::U16,
        T::Int16 => Sample::I16,
        T::Uint32 => Sample::U32,
        T::Int32 => Sample::I32,
        T::Float32 => Sample::F32,
        T::Float64 => Sample::F64,
        _ => return None,
    })
}

/// The file's index-to-world frame (NIfTI-1, "methods" 3, 2 and 1 in that order).
fn frame(h: &NiftiHeader) -> std::result::Result<FileFrame, String> {
    let v = |a: [f32; 3]| DVec3::from_array(a.map(f64::from));
    let frame = if h.sform_code > 0 {
        let (x, y, z) = (h.srow_x, h.srow_y, h.srow_z);
        FileFrame {
            origin: v([x[3], y[3], z[3]]),
            axes: [0, 1, 2].map(|i| v([x[i], y[i], z[i]])),
        }
    } else if h.qform_code > 0 {
        let (b, c, d) = (
            f64::from(h.quatern_b),
            f64::from(h.quatern_c),
            f64::from(h.quatern_d),
        );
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
        let step = [h.pixdim[1], h.pixdim[2], h.pixdim[3]].map(f64::from);
        let scale = [step[0], step[1], step[2] * qfac];
        FileFrame {
            origin: v([h.quatern_x, h.quatern_y, h.quatern_z]),
            axes: [0, 1, 2].map(|i| DVec3::new(rows[0][i], rows[1][i], rows[2][i]) * scale[i]),
        }
    } else {
        let step = [h.pixdim[1], h.pixdim[2], h.pixdim[3]].map(|s| f64::from(s.abs()));
        FileFrame::aligned(DVec3::ZERO, DVec3::from_array(step))
    };
    if !(frame.origin.is_finite() && frame.axes.iter().all(|a| a.is_finite())) {
        return Err("its frame (sform, qform or pixdim) holds a non-finite number".into());
    }
    Ok(frame)
}
