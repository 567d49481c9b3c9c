//! Volumes read from files: raw samples with the geometry given in the scene. The samples are
//! converted to f32 once on load; the cell builder copies only the cells the surface passes.
//!
//! Invariants: `data.len() == dims.x * dims.y * dims.z`, x fastest, then y, then z (SPEC 1);
//! the byte count is checked against the header before anything is allocated.

use std::path::Path;

use glam::{DVec3, UVec3};

use super::{Frame, MAX_DIM};
use crate::error::{Error, Result};

#[derive(Clone, Debug)]
pub struct Volume {
    pub dims: UVec3,
    /// Where the nodes are in the world (the file's own frame; for a raw file, the scene's
    /// spacing from the origin).
    pub frame: Frame,
    pub data: Vec<f32>,
}

/// A raw file's sample type, as a scene names it (`u8`, `u16`, `i16`, `f32`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleType {
    U8,
    U16,
    I16,
    F32,
}

impl SampleType {
    pub fn bytes(self) -> u64 {
        match self {
            SampleType::U8 => 1,
            SampleType::U16 | SampleType::I16 => 2,
            SampleType::F32 => 4,
        }
    }
}

/// How a raw file is laid out.
#[derive(Clone, Debug)]
pub struct RawLayout {
    pub dims: UVec3,
    pub sample: SampleType,
    pub big_endian: bool,
    pub offset: u64,
    pub spacing: DVec3,
}

impl Volume {
    #[inline]
    pub fn value(&self, i: u32, j: u32, k: u32) -> f32 {
        let idx =
            i as usize + self.dims.x as usize * (j as usize + self.dims.y as usize * k as usize);
        self.data[idx]
    }

    /// Reads raw samples. `max_bytes` bounds what may be allocated; the file's length must be
    /// exactly `offset + dims * sample size`, so a truncated or padded file is refused before
    /// anything is read into memory.
    pub fn read_raw(path: &Path, layout: &RawLayout, max_bytes: u64) -> Result<Volume> {
        let bad = |msg: String| Error::Usage(format!("{}: {msg}", path.display()));
        let (dims, count) =
            check_dims(layout.dims.to_array().map(u64::from), max_bytes).map_err(bad)?;
        let bytes = count as u64 * layout.sample.bytes();
        let meta = regular_file(path, "a volume file")?;
        let expected = layout.offset.saturating_add(bytes);
        if meta.len() != expected {
            return Err(bad(format!(
                "has {} bytes, but dims {:?} of {:?} after an offset of {} need {expected}",
                meta.len(),
                dims.to_array(),
                layout.sample,
                layout.offset
            )));
        }
        // Read no more than the length checked above, in case the file changes meanwhile.
        let mut raw = Vec::with_capacity(expected as usize);
        std::io::Read::read_to_end(
            &mut std::io::Read::take(
                std::fs::File::open(path).map_err(|e| Error::io(path, e))?,
                expected,
            ),
            &mut raw,
        )
        .map_err(|e| Error::io(path, e))?;
        if raw.len() as u64 != expected {
            return Err(bad(format!(
                "ends after {} of {expected} bytes while being read",
                raw.len()
            )));
        }
        let body = &raw[layout.offset as usize..];
        let data = decode(body, layout.sample, layout.big_endian);
        if let Some(at) = data.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("sample {at} is not a finite number")));
        }
        Ok(Volume {
            dims,
            frame: Frame::new(DVec3::ZERO, layout.spacing),
            data,
        })
    }
}

/// Checks dims that a file gives before anything is allocated: each from 2 to [`MAX_DIM`]
/// nodes, and their f32 samples within `max_bytes`. Returns the dims and the sample count.
pub(crate) fn check_dims(
    dims: [u64; 3],
    max_bytes: u64,
) -> std::result::Result<(UVec3, usize), String> {
    if dims.iter().any(|&n| !(2..=MAX_DIM as u64).contains(&n)) {
        return Err(format!(
            "dims {dims:?}: every axis needs from 2 to {MAX_DIM} nodes"
        ));
    }
    // At most 2^48 samples: no product below overflows.
    let count = dims[0] * dims[1] * dims[2];
    if count * 4 > max_bytes {
        return Err(format!(
            "{count} samples need {} MiB, more than the memory budget of {} MiB",
            (count * 4) >> 20,
            max_bytes >> 20
        ));
    }
    let count = usize::try_from(count)
        .map_err(|_| format!("{count} samples do not fit this machine's address space"))?;
    Ok((
        UVec3::new(dims[0] as u32, dims[1] as u32, dims[2] as u32),
        count,
    ))
}

/// The metadata of `path` if it is a regular file; a directory or a device (which could block
/// or never end) is refused before it is opened.
pub(crate) fn regular_file(path: &Path, what: &str) -> Result<std::fs::Metadata> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.is_dir() {
        return Err(Error::Usage(format!(
            "{}: is a directory, expected {what}",
            path.display()
        )));
    }
    if !meta.is_file() {
        return Err(Error::Usage(format!(
            "{}: is not a regular file, expected {what}",
            path.display()
        )));
    }
    Ok(meta)
}

fn decode(body: &[u8], sample: SampleType, big: bool) -> Vec<f32> {
    match sample {
        SampleType::U8 => body.iter().map(|&b| b as f32).collect(),
        SampleType::U16 => decode_as(body, big, u16::from_le_bytes),
        SampleType::I16 => decode_as(body, big, i16::from_le_bytes),
        SampleType::F32 => decode_as(body, big, f32::from_le_bytes),
    }
}

/// `body` as samples of `N` bytes each, read by `from_le` after reversing each sample's bytes
/// where the file is big-endian.
fn decode_as<T: Into<f32>, const N: usize>(
    body: &[u8],
    big: bool,
    from_le: fn([u8; N]) -> T,
) -> Vec<f32> {
    body.chunks_exact(N)
        .map(|c| {
            let mut a: [u8; N] = c.try_into().expect("N bytes");
            if big {
                a.reverse();
            }
            from_le(a).into()
        })
        .collect()
}

/// Largest INRIMAGE header read: headers are a multiple of 256 bytes and end with `##}\n`.
const INR_MAX_HEADER: usize = 64 * 1024;

impl Volume {
    /// Reads an INRIMAGE-4 file (`.inr`, as CGAL writes it): a text header of `KEY=value` lines
    /// (`XDIM`, `YDIM`, `ZDIM`, `VDIM`, `TYPE`, `PIXSIZE`, `CPU`, `VX`, `VY`, `VZ`) padded to a
    /// multiple of 256 bytes, then the samples, x fastest. The voxel size is the file's spacing.
    pub fn read_inr(path: &Path, max_bytes: u64) -> Result<Volume> {
        let bad = |msg: String| Error::Usage(format!("{}: {msg}", path.display()));
        regular_file(path, "an .inr file")?;
        let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let mut head = Vec::new();
        std::io::Read::read_to_end(
            &mut std::io::Read::take(&mut file, INR_MAX_HEADER as u64),
            &mut head,
        )
        .map_err(|e| Error::io(path, e))?;
        if !head.starts_with(b"#INRIMAGE-4#{") {
            return Err(bad(
                "not an INRIMAGE-4 file (no #INRIMAGE-4#{ header)".into()
            ));
        }
        let end = head
            .windows(4)
            .position(|w| w == b"##}\n")
            .map(|p| p + 4)
            .ok_or_else(|| bad("the header does not end with ##} within 64 KiB".into()))?;
        let text = String::from_utf8_lossy(&head[..end]);
        let mut keys = std::collections::HashMap::new();
        for line in text.lines().skip(1) {
            if let Some((k, v)) = line.split_once('=') {
                keys.insert(k.trim().to_string(), v.trim().to_string());
            }
        }
        let int = |k: &str| -> Result<u32> {
            let v = keys
                .get(k)
                .ok_or_else(|| bad(format!("the header has no {k}")))?;
            v.parse::<u32>()
                .ok()
                .filter(|&n| n >= 1)
                .ok_or_else(|| bad(format!("{k}={v} is not a positive whole number")))
        };
        let dims = UVec3::new(int("XDIM")?, int("YDIM")?, int("ZDIM")?);
        if keys.get("VDIM").is_some_and(|v| v != "1") {
            return Err(bad(format!(
                "VDIM={}: only scalar volumes (VDIM=1) are read",
                keys["VDIM"]
            )));
        }
        let ty = keys.get("TYPE").map(String::as_str).unwrap_or("");
        let bits = keys
            .get("PIXSIZE")
            .and_then(|p| p.split_whitespace().next())
            .and_then(|n| n.parse::<u32>().ok())
            .ok_or_else(|| bad("the header has no PIXSIZE (for example PIXSIZE=32 bits)".into()))?;
        let sample = match (ty, bits) {
            ("float", 32) => SampleType::F32,
            ("unsigned fixed", 8) => SampleType::U8,
            ("unsigned fixed", 16) => SampleType::U16,
            ("signed fixed", 16) => SampleType::I16,
            _ => {
                return Err(bad(format!(
                    "TYPE={ty} with PIXSIZE={bits} bits is not supported (float 32, unsigned fixed 8 or 16, signed fixed 16)"
                )));
            }
        };
        let big_endian = match keys.get("CPU").map(String::as_str) {
            None | Some("decm") | Some("alpha") | Some("pc") => false,
            Some("sun") | Some("sgi") => true,
            Some(other) => {
                return Err(bad(format!(
                    "CPU={other}: expected decm, alpha, pc, sun or sgi"
                )));
            }
        };
        let mut spacing = DVec3::ONE;
        for (a, k) in ["VX", "VY", "VZ"].iter().enumerate() {
            if let Some(v) = keys.get(*k) {
                spacing[a] = v
                    .parse::<f64>()
                    .ok()
                    .filter(|s| s.is_finite() && *s > 0.0)
                    .ok_or_else(|| bad(format!("{k}={v} is not a positive voxel size")))?;
            }
        }
        let layout = RawLayout {
            dims,
            sample,
            big_endian,
            offset: end as u64,
            spacing,
        };
        Volume::read_raw(path, &layout, max_bytes)
    }
}
