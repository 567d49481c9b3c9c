//! Decoding the volume formats with a header of their own (NRRD, MetaImage, NIfTI): the text
//! header's lines, the stored types, and a decoder that turns a byte stream into f32 samples a fixed-size chunk at
//! a time, straight into the output.
//!
//! Invariant: the output is reserved once, for the sample count the header gives (which the
//! caller has checked against the memory budget), when the first bytes arrive; a stream that
//! holds more than it should is never held, since at most `want` bytes are asked of it.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, Read, Take};
use std::path::Path;

use super::volume::regular_file;
use crate::error::{Error, Result};

/// The most bytes a text header may take before its end (NRRD's blank line, MetaImage's
/// `ElementDataFile`); a file that goes on longer is not such a header.
pub const MAX_HEADER: u64 = 1 << 20;

/// A text header read a line at a time, at most [`MAX_HEADER`] bytes of it.
pub struct HeaderLines<'a> {
    path: &'a Path,
    /// What an empty file was expected to hold, for its message ("an NRRD header").
    expected: &'static str,
    r: BufReader<Take<File>>,
    buf: Vec<u8>,
    /// The number of the last line read (from 1).
    n: usize,
    /// Bytes read so far: where the next line starts.
    pos: u64,
}

/// One header line, without its line end (LF or CRLF).
pub struct Line<'b> {
    pub n: usize,
    pub text: &'b [u8],
    /// Whether a line end closed it (the last line of a file may have none).
    pub ended: bool,
    /// Where the line after it starts.
    pub next: u64,
}

impl<'a> HeaderLines<'a> {
    /// Opens `path`, which must be a regular file (`file` names what it should be, "an NRRD
    /// file"), for its header (`header`, what an empty file lacks: "an NRRD header").
    pub fn open(path: &'a Path, file: &str, header: &'static str) -> Result<Self> {
        regular_file(path, file)?;
        let f = File::open(path).map_err(|e| Error::io(path, e))?;
        Ok(HeaderLines {
            path,
            expected: header,
            r: BufReader::new(f.take(MAX_HEADER)),
            buf: Vec::new(),
            n: 0,
            pos: 0,
        })
    }

    /// The next line; `None` where the file ends. An empty file, and a header that does not
    /// end within [`MAX_HEADER`], are errors.
    pub fn next_line(&mut self) -> Result<Option<Line<'_>>> {
        let bad = |msg: String| Error::Usage(format!("{}: {msg}", self.path.display()));
        self.n += 1;
        self.buf.clear();
        let got = self
            .r
            .read_until(b'\n', &mut self.buf)
            .map_err(|e| Error::io(self.path, e))?;
        if got == 0 {
            if self.n == 1 {
                return Err(bad(format!("is empty, expected {}", self.expected)));
            }
            if self.pos >= MAX_HEADER {
                return Err(bad(format!(
                    "the header does not end within {} KiB",
                    MAX_HEADER >> 10
                )));
            }
            return Ok(None);
        }
        self.pos += got as u64;
        let ended = self.buf.last() == Some(&b'\n');
        let text = self.buf.strip_suffix(b"\n").unwrap_or(&self.buf);
        let text = text.strip_suffix(b"\r").unwrap_or(text);
        Ok(Some(Line {
            n: self.n,
            text,
            ended,
            next: self.pos,
        }))
    }
}

/// A text header's values by key, each with the line it is on; the messages about a key name
/// the file, the line and the key.
pub struct HeaderKeys<'a> {
    path: &'a Path,
    map: BTreeMap<String, (usize, String)>,
    /// How a missing key is named ("'type' field", "NDims line").
    missing: fn(&str) -> String,
}

impl<'a> HeaderKeys<'a> {
    pub fn new(path: &'a Path, missing: fn(&str) -> String) -> Self {
        HeaderKeys {
            path,
            map: BTreeMap::new(),
            missing,
        }
    }

    /// Adds `key` from line `n`; a key given twice is refused.
    pub fn insert(&mut self, n: usize, key: &str, value: &str) -> Result<()> {
        if let Some((first, _)) = self.map.get(key) {
            return Err(Error::Usage(format!(
                "{}: line {n}: {} is given twice (first on line {first})",
                self.path.display(),
                clip(key)
            )));
        }
        self.map.insert(key.to_string(), (n, value.to_string()));
        Ok(())
    }

    /// The line and value of `key`, if given.
    pub fn get(&self, key: &str) -> Option<(usize, &str)> {
        self.map.get(key).map(|(l, v)| (*l, v.as_str()))
    }

    /// The line and value of `key`, which the header must give.
    pub fn need(&self, key: &str) -> Result<(usize, &str)> {
        self.get(key).ok_or_else(|| {
            Error::Usage(format!(
                "{}: the header has no {}",
                self.path.display(),
                (self.missing)(key)
            ))
        })
    }

    /// Refuses `key` where the header gives it a value other than `only`; `why` says what is
    /// read.
    pub fn only(&self, key: &str, only: &str, why: &str) -> Result<()> {
        match self.get(key) {
            Some((l, v)) if v != only => Err(self.bad(l, key, format!("'{}': {why}", clip(v)))),
            _ => Ok(()),
        }
    }

    /// What is wrong with `key` on `line`.
    pub fn bad(&self, line: usize, key: &str, msg: String) -> Error {
        Error::Usage(format!(
            "{}: line {line}: {key}: {msg}",
            self.path.display()
        ))
    }
}

/// What went wrong reading a `what` (gzip, zlib, bzip2) stream, for the message.
pub fn stream_error(what: &str, e: std::io::Error) -> String {
    if e.kind() == std::io::ErrorKind::UnexpectedEof {
        format!("the {what} stream is truncated")
    } else {
        format!("bad {what} data: {e}")
    }
}

/// Whether the stream ends here. Reading on reaches a compressed stream's end and checks its
/// checksum; surplus data is not kept (at most one byte of it is read).
pub fn ends_here(z: &mut impl Read) -> std::io::Result<bool> {
    Ok(fill(z, &mut [0u8; 1])? == 0)
}

/// Decodes a compressed `what` (gzip, zlib, bzip2) stream into `out`: `skip` bytes passed
/// over, then exactly `want` bytes of samples, and the stream must end there. `needs` names
/// what asks for the bytes, for the messages ("DimSize [2, 2, 2] needs").
pub fn decompress(
    mut z: impl Read,
    what: &str,
    skip: u64,
    want: u64,
    needs: &str,
    out: &mut Samples,
) -> std::result::Result<(), String> {
    let corrupt = |e| stream_error(what, e);
    let passed = std::io::copy(&mut (&mut z).take(skip), &mut std::io::sink()).map_err(corrupt)?;
    if passed < skip {
        return Err(format!(
            "the {what} stream ends within the byte skip of {skip} (truncated)"
        ));
    }
    stream(&mut z, want, out).map_err(corrupt)?.map_err(|got| {
        format!("the {what} stream ends after {got} of the {want} bytes that {needs} (truncated)")
    })?;
    if !ends_here(&mut z).map_err(corrupt)? {
        return Err(format!(
            "the {what} stream holds more than the {want} bytes that {needs}"
        ));
    }
    Ok(())
}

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
