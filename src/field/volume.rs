//! Volumes read from files: raw samples with the geometry given in the scene. The samples are
//! converted to f32 once on load; the cell builder copies only the cells the surface passes.
//!
//! Invariants: `data.len() == dims.x * dims.y * dims.z`, x fastest, then y, then z (SPEC 1);
//! the byte count is checked against the header before anything is allocated.

use std::path::Path;

use glam::{DVec3, UVec3};

use crate::error::{Error, Result};

#[derive(Clone, Debug)]
pub struct Volume {
    pub dims: UVec3,
    pub spacing: DVec3,
    pub origin: DVec3,
    pub data: Vec<f32>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleType {
    U8,
    U16,
    I16,
    F32,
}

impl SampleType {
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "u8" => SampleType::U8,
            "u16" => SampleType::U16,
            "i16" => SampleType::I16,
            "f32" => SampleType::F32,
            _ => return None,
        })
    }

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
        let count = (layout.dims.x as u64)
            .checked_mul(layout.dims.y as u64)
            .and_then(|n| n.checked_mul(layout.dims.z as u64))
            .ok_or_else(|| bad(format!("dims {:?} overflow", layout.dims.to_array())))?;
        let bytes = count
            .checked_mul(layout.sample.bytes())
            .ok_or_else(|| bad(format!("dims {:?} overflow", layout.dims.to_array())))?;
        if count.saturating_mul(4) > max_bytes {
            return Err(bad(format!(
                "{count} samples need {} MiB, more than the memory budget of {} MiB",
                (count * 4) >> 20,
                max_bytes >> 20
            )));
        }
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        if meta.is_dir() {
            return Err(bad("is a directory, expected a volume file".into()));
        }
        let expected = layout.offset.saturating_add(bytes);
        if meta.len() != expected {
            return Err(bad(format!(
                "has {} bytes, but dims {:?} of {:?} after an offset of {} need {expected}",
                meta.len(),
                layout.dims.to_array(),
                layout.sample,
                layout.offset
            )));
        }
        let raw = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let body = &raw[layout.offset as usize..];
        let data = decode(body, layout.sample, layout.big_endian);
        if let Some(at) = data.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("sample {at} is not a finite number")));
        }
        Ok(Volume {
            dims: layout.dims,
            spacing: layout.spacing,
            origin: DVec3::ZERO,
            data,
        })
    }
}

fn decode(body: &[u8], sample: SampleType, big: bool) -> Vec<f32> {
    match sample {
        SampleType::U8 => body.iter().map(|&b| b as f32).collect(),
        SampleType::U16 => body
            .chunks_exact(2)
            .map(|c| {
                let a = [c[0], c[1]];
                (if big {
                    u16::from_be_bytes(a)
                } else {
                    u16::from_le_bytes(a)
                }) as f32
            })
            .collect(),
        SampleType::I16 => body
            .chunks_exact(2)
            .map(|c| {
                let a = [c[0], c[1]];
                (if big {
                    i16::from_be_bytes(a)
                } else {
                    i16::from_le_bytes(a)
                }) as f32
            })
            .collect(),
        SampleType::F32 => body
            .chunks_exact(4)
            .map(|c| {
                let a = [c[0], c[1], c[2], c[3]];
                if big {
                    f32::from_be_bytes(a)
                } else {
                    f32::from_le_bytes(a)
                }
            })
            .collect(),
    }
}
