//! Decoding samples of the volume formats with a header of their own (NRRD, MetaImage): the
//! stored types, and a decoder that turns a byte stream into f32 samples a fixed-size chunk at
//! a time, straight into the output.
//!
//! Invariant: the output is reserved once, for the sample count the header gives (which the
//! caller has checked against the memory budget), when the first bytes arrive; a stream that
//! holds more than it should is never held, since at most `want` bytes are asked of it.

use std::io::Read;
use std::path::Path;

use crate::error::{Error, Result};

/// Bytes decoded at a time; a multiple of every sample size.
pub const CHUNK: usize = 1 << 16;

/// A stored sample type (each format names them its own way).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sample {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl Sample {
    pub fn bytes(self) -> usize {
        match self {
            Sample::I8 | Sample::U8 => 1,
            Sample::I16 | Sample::U16 => 2,
            Sample::I32 | Sample::U32 | Sample::F32 => 4,
            Sample::I64 | Sample::U64 | Sample::F64 => 8,
        }
    }
}

/// The output being filled, and how to decode into it.
pub struct Samples {
    pub sample: Sample,
    pub big_endian: bool,
    /// Samples the header calls for, checked against the budget; reserved when the first
    /// bytes arrive, so a file refused for its length allocates nothing.
    pub count: usize,
    pub data: Vec<f32>,
}

impl Samples {
    /// Decodes whole samples; `bytes.len()` is a multiple of the sample size.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.data.capacity() == 0 {
            self.data.reserve_exact(self.count);
        }
        fn each<const N: usize>(
            out: &mut Vec<f32>,
            bytes: &[u8],
            big: bool,
            f: impl Fn([u8; N]) -> f32,
        ) {
            out.extend(bytes.chunks_exact(N).map(|c| {
                let mut a: [u8; N] = c.try_into().expect("chunks_exact gives N bytes");
                if big {
                    a.reverse();
                }
                f(a)
            }));
        }
        let (out, big) = (&mut self.data, self.big_endian);
        match self.sample {
            Sample::I8 => each(out, bytes, big, |a: [u8; 1]| i8::from_le_bytes(a) as f32),
            Sample::U8 => each(out, bytes, big, |a: [u8; 1]| a[0] as f32),
            Sample::I16 => each(out, bytes, big, |a| i16::from_le_bytes(a) as f32),
            Sample::U16 => each(out, bytes, big, |a| u16::from_le_bytes(a) as f32),
            Sample::I32 => each(out, bytes, big, |a| i32::from_le_bytes(a) as f32),
            Sample::U32 => each(out, bytes, big, |a| u32::from_le_bytes(a) as f32),
            Sample::I64 => each(out, bytes, big, |a| i64::from_le_bytes(a) as f32),
            Sample::U64 => each(out, bytes, big, |a| u64::from_le_bytes(a) as f32),
            Sample::F32 => each(out, bytes, big, f32::from_le_bytes),
            Sample::F64 => each(out, bytes, big, |a| f64::from_le_bytes(a) as f32),
        }
    }
}

/// Reads as much as there is up to `buf.len()`: short only at the end of the stream.
pub fn fill(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// Decodes exactly `want` bytes from `r` into `out`; `Err(got)` when the stream ends early.
pub fn stream(
    r: &mut impl Read,
    want: u64,
    out: &mut Samples,
) -> std::io::Result<std::result::Result<(), u64>> {
    let mut buf = vec![0u8; CHUNK];
    let mut got = 0u64;
    while got < want {
        let n = (want - got).min(CHUNK as u64) as usize;
        let read = fill(r, &mut buf[..n])?;
        // Whole samples only: `want` and `CHUNK` are multiples of the sample size, so a short
        // read is the end of the stream.
        let whole = read - read % out.sample.bytes();
        out.push(&buf[..whole]);
        got += read as u64;
        if read < n {
            return Ok(Err(got));
        }
    }
    Ok(Ok(()))
}

/// A value quoted in a message, cut short so that a hostile header cannot flood the terminal.
pub fn clip(s: &str) -> String {
    let mut out: String = s.chars().take(60).collect();
    if out.len() < s.len() {
        out.push('…');
    }
    out
}

/// A header's axis sizes: `count` positive whole numbers (`of` names what asks for them, for
/// the message).
pub fn sizes(v: &str, count: usize, of: &str) -> std::result::Result<Vec<u64>, String> {
    let sizes: Vec<u64> = v
        .split_whitespace()
        .map(|s| s.parse::<u64>().ok().filter(|&n| n >= 1))
        .collect::<Option<_>>()
        .ok_or_else(|| format!("'{}' are not positive whole numbers", clip(v)))?;
    if sizes.len() != count {
        return Err(format!("{} numbers for {of}", sizes.len()));
    }
    Ok(sizes)
}

/// A header's dimension: 3, or 4 (with one axis of size 1, which the caller checks); `what`
/// says which the format takes, for the message.
pub fn three_or_four(v: &str, what: &str) -> std::result::Result<usize, String> {
    match v.parse() {
        Ok(d @ (3 | 4)) => Ok(d),
        _ => Err(format!("'{}': only 3D volumes are read ({what})", clip(v))),
    }
}

/// A data file named by the header at `header` (or the header itself): its name for messages
/// and its length, once it is known to be a regular file (a named pipe would block).
pub fn data_part(header: &Path, part: &Path) -> Result<(String, u64)> {
    let name = if part == header {
        header.display().to_string()
    } else {
        format!("{}: data file {}", header.display(), part.display())
    };
    let meta = std::fs::metadata(part).map_err(|e| Error::Usage(format!("{name}: {e}")))?;
    let why = if meta.is_dir() {
        "is a directory, expected a data file"
    } else if !meta.is_file() {
        "is not a regular file"
    } else {
        return Ok((name, meta.len()));
    };
    Err(Error::Usage(format!("{name}: {why}")))
}
