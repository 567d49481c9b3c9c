//! Encapsulated (compressed) pixel data: the syntaxes whose frames are decoded, a file's
//! fragments cut into its frames, and each frame checked, then decoded by the codecs of the
//! transfer syntax registry (`dicom-transfer-syntax-registry`, the ones `dicom-pixeldata`
//! calls) into the bytes an uncompressed little-endian file holds for it.
//!
//! Decoded: JPEG baseline and extended (8-bit samples), JPEG lossless (processes 14 and 14
//! SV1, 2 to 16 bits), JPEG 2000 (lossless and lossy) and RLE lossless, 8 or 16 bits
//! allocated.
//!
//! Invariants: a frame reaches a codec only once its own header (JPEG's frame header, JPEG
//! 2000's image and tile size, RLE's segment table and the lengths its segments decode to)
//! agrees with the slice's Rows, Columns, one sample per pixel and BitsAllocated, which the
//! volume's memory budget has already counted: the codecs reserve what those headers say, and
//! copy into a buffer the DICOM header sized without checking that it fits. What a codec gives
//! back is checked against Rows × Columns × BitsAllocated before it is used, and a codec that
//! panics all the same is caught and its frame refused.

use std::borrow::Cow;
use std::panic::{AssertUnwindSafe, catch_unwind};

use dicom_core::value::C;
use dicom_encoding::adapters::{PixelDataObject, RawPixelData};
use dicom_encoding::transfer_syntax::{Codec as TsCodec, TransferSyntaxIndex};
use dicom_transfer_syntax_registry::TransferSyntaxRegistry;

use super::Layout;

/// How a syntax's frames are coded, for the check before its codec runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    Jpeg,
    Jpeg2000,
    Rle,
}

/// A compressed transfer syntax whose frames are decoded.
#[derive(Debug)]
pub struct Codec {
    pub uid: &'static str,
    pub name: &'static str,
    pub kind: Kind,
    /// Whether it always loses detail (JPEG's DCT processes); JPEG 2000 says so frame by
    /// frame, by its wavelet.
    pub lossy: bool,
}

pub const CODECS: [Codec; 7] = [
    Codec {
        uid: "1.2.840.10008.1.2.4.50",
        name: "JPEG baseline",
        kind: Kind::Jpeg,
        lossy: true,
    },
    Codec {
        uid: "1.2.840.10008.1.2.4.51",
        name: "JPEG extended",
        kind: Kind::Jpeg,
        lossy: true,
    },
    Codec {
        uid: "1.2.840.10008.1.2.4.57",
        name: "JPEG lossless",
        kind: Kind::Jpeg,
        lossy: false,
    },
    Codec {
        uid: "1.2.840.10008.1.2.4.70",
        name: "JPEG lossless (first-order prediction)",
        kind: Kind::Jpeg,
        lossy: false,
    },
    Codec {
        uid: "1.2.840.10008.1.2.4.90",
        name: "JPEG 2000 lossless",
        kind: Kind::Jpeg2000,
        lossy: false,
    },
    Codec {
        uid: "1.2.840.10008.1.2.4.91",
        name: "JPEG 2000",
        kind: Kind::Jpeg2000,
        lossy: false,
    },
    Codec {
        uid: "1.2.840.10008.1.2.5",
        name: "RLE lossless",
        kind: Kind::Rle,
        lossy: false,
    },
];

/// The codec of the syntax `uid`, if it is one decoded.
pub fn codec(uid: &str) -> Option<&'static Codec> {
    CODECS.iter().find(|c| c.uid == uid)
}

/// The frames of encapsulated pixel data, `frames` of them, from its fragments and basic
/// offset table (byte offsets of each frame's first fragment, counted from the first
/// fragment's item tag): one fragment a frame, all fragments for a single frame, or the runs
/// the offset table marks.
pub fn frames(
    offsets: &[u32],
    fragments: C<Vec<u8>>,
    frames: usize,
) -> Result<Vec<Vec<u8>>, String> {
    if fragments.is_empty() {
        return Err("its encapsulated pixel data holds no fragments".into());
    }
    if fragments.len() == frames {
        return Ok(fragments.into_vec());
    }
    if frames == 1 {
        return Ok(vec![fragments.concat()]);
    }
    if offsets.len() != frames {
        return Err(format!(
            "its encapsulated pixel data holds {} fragments for {frames} frames, and its basic offset table {} offsets: which fragments make which frame is not known",
            fragments.len(),
            offsets.len()
        ));
    }
    // Where each fragment starts (its item header is 8 bytes).
    let mut starts = Vec::with_capacity(fragments.len());
    let mut at = 0u64;
    for f in &fragments {
        starts.push(at);
        at += f.len() as u64 + 8;
    }
    let mut first = Vec::with_capacity(frames);
    for (i, &o) in offsets.iter().enumerate() {
        let k = starts.binary_search(&(o as u64)).map_err(|_| {
            format!(
                "its basic offset table puts frame {} at byte {o}, where no fragment starts",
                i + 1
            )
        })?;
        if first.last().is_some_and(|&p| p >= k) || (i == 0 && k != 0) {
            return Err(format!(
                "its basic offset table's offsets do not increase from 0 (frame {} at byte {o})",
                i + 1
            ));
        }
        first.push(k);
    }
    first.push(fragments.len());
    Ok(first
        .windows(2)
        .map(|w| fragments[w[0]..w[1]].concat())
        .collect())
}

/// Frame `index` (from 0) of a slice, `data`, decoded by `codec` into the little-endian
/// samples of `l`; or why not, for the message that names the file.
pub fn decode(
    codec: &Codec,
    l: &Layout,
    photometric: &str,
    data: &[u8],
    index: usize,
) -> Result<Vec<u8>, String> {
    let frame = format!("frame {} ({})", index + 1, codec.name);
    if ![8, 16].contains(&l.bits) {
        return Err(format!(
            "{frame}: BitsAllocated is {}; compressed frames of 8 or 16 bits are read",
            l.bits
        ));
    }
    let rows = u16::try_from(l.rows).map_err(|_| format!("Rows {} is over 65535", l.rows))?;
    let columns =
        u16::try_from(l.columns).map_err(|_| format!("Columns {} is over 65535", l.columns))?;
    match codec.kind {
        Kind::Jpeg => check_jpeg(data, l),
        Kind::Jpeg2000 => check_jpeg2000(data, l).map(|_| ()),
        Kind::Rle => check_rle(data, l),
    }
    .map_err(|m| format!("{frame}: {m}"))?;
    let Some(TsCodec::EncapsulatedPixelData(Some(reader), _)) =
        TransferSyntaxRegistry.get(codec.uid).map(|ts| ts.codec())
    else {
        return Err(format!("{frame}: no decoder for it is built"));
    };
    let src = OneFrame {
        uid: codec.uid,
        rows,
        columns,
        bits: l.bits,
        stored: l.stored,
        photometric,
        data,
    };
    let mut out = Vec::new();
    match catch_unwind(AssertUnwindSafe(|| reader.decode_frame(&src, 0, &mut out))) {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(format!("{frame} does not decode: {}", one_line(&e))),
        Err(_) => return Err(format!("{frame} does not decode: its decoder failed")),
    }
    let want = l.frame_bytes();
    if out.len() as u64 != want {
        return Err(format!(
            "{frame} decodes to {} bytes, but {} rows × {} columns of {} bits need {want}",
            out.len(),
            l.rows,
            l.columns,
            l.bits
        ));
    }
    Ok(out)
}

/// Whether a JPEG 2000 frame is coded by the irreversible (9-7) wavelet, which loses detail;
/// `false` for data that is not JPEG 2000.
pub fn jpeg2000_is_lossy(data: &[u8], l: &Layout) -> bool {
    check_jpeg2000(data, l).unwrap_or(false)
}

/// An error and its causes on one line.
fn one_line(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let c_text = c.to_string();
        // Wrappers often repeat their cause's message.
        if !s.ends_with(&c_text) {
            s += &format!(": {c_text}");
        }
        cause = c.source();
    }
    s.replace(['\n', '\r'], " ")
}

fn be16(d: &[u8], at: usize) -> Option<usize> {
    Some(u16::from_be_bytes(d.get(at..at + 2)?.try_into().ok()?) as usize)
}

fn be32(d: &[u8], at: usize) -> Option<u64> {
    Some(u32::from_be_bytes(d.get(at..at + 4)?.try_into().ok()?) as u64)
}

/// A JPEG frame's header (SOFn) must give the slice's size, one component, and samples of
/// the width BitsAllocated gives: jpeg-decoder returns 1 byte a sample at 8 bits of
/// precision, 2 otherwise.
fn check_jpeg(d: &[u8], l: &Layout) -> Result<(), String> {
    let cut = || "its JPEG data ends before its frame header (truncated)".to_string();
    if !d.starts_with(&[0xFF, 0xD8]) {
        return Err("its data is not JPEG (no start-of-image marker)".into());
    }
    let mut at = 2;
    loop {
        if *d.get(at).ok_or_else(cut)? != 0xFF {
            return Err(format!("its JPEG data has no marker at byte {at}"));
        }
        while d.get(at) == Some(&0xFF) {
            at += 1;
        }
        let marker = *d.get(at).ok_or_else(cut)?;
        at += 1;
        match marker {
            // Frame headers: not DHT (C4), JPG (C8) and DAC (CC).
            0xC0..=0xCF if ![0xC4, 0xC8, 0xCC].contains(&marker) => {
                let p = *d.get(at + 2).ok_or_else(cut)? as u32;
                let (y, x) = (
                    be16(d, at + 3).ok_or_else(cut)?,
                    be16(d, at + 5).ok_or_else(cut)?,
                );
                let n = *d.get(at + 7).ok_or_else(cut)?;
                if (x, y) != (l.columns as usize, l.rows as usize) {
                    return Err(format!(
                        "its JPEG data is {x} × {y} pixels, but the header says {} columns × {} rows",
                        l.columns, l.rows
                    ));
                }
                if n != 1 {
                    return Err(format!(
                        "its JPEG data has {n} components; one sample per pixel is read"
                    ));
                }
                let lossless = [0xC3, 0xC7, 0xCB, 0xCF].contains(&marker);
                if !lossless && p != 8 {
                    return Err(format!(
                        "its JPEG data has {p}-bit samples coded by the DCT (JPEG extended), which the JPEG decoder does not read (8-bit DCT and lossless JPEG are read)"
                    ));
                }
                let bytes = if p == 8 { 1 } else { 2 };
                if bytes * 8 != l.bits as u32 {
                    return Err(format!(
                        "its JPEG data has {p}-bit samples, decoded to {bytes} byte{} each, but BitsAllocated is {}",
                        if bytes == 1 { "" } else { "s" },
                        l.bits
                    ));
                }
                return Ok(());
            }
            0xD9 | 0xDA => return Err("its JPEG data has no frame header".into()),
            0x01 | 0xD0..=0xD7 => {}
            _ => at += be16(d, at).ok_or_else(cut)?,
        }
    }
}

/// A JPEG 2000 codestream's image and tile size (SIZ) must give the slice's size, one
/// component at full resolution, of at most BitsAllocated bits, in at most [`MAX_TILES`]
/// tiles (the decoder keeps a record for every tile). Returns whether the coding style (COD)
/// names the irreversible wavelet.
fn check_jpeg2000(d: &[u8], l: &Layout) -> Result<bool, String> {
    let cut = || "its JPEG 2000 data ends within its main header (truncated)".to_string();
    let d = codestream(d)?;
    if !d.starts_with(&[0xFF, 0x4F, 0xFF, 0x51]) {
        return Err("its data is not a JPEG 2000 codestream (no SOC and SIZ markers)".into());
    }
    let g = |i: usize| be32(d, 8 + 4 * i).ok_or_else(cut);
    let (x, y, x0, y0, tx, ty, tx0, ty0) = (g(0)?, g(1)?, g(2)?, g(3)?, g(4)?, g(5)?, g(6)?, g(7)?);
    let n = be16(d, 40).ok_or_else(cut)?;
    let (w, h) = (x.saturating_sub(x0), y.saturating_sub(y0));
    if (w, h) != (l.columns as u64, l.rows as u64) {
        return Err(format!(
            "its JPEG 2000 data is {w} × {h} pixels, but the header says {} columns × {} rows",
            l.columns, l.rows
        ));
    }
    if n != 1 {
        return Err(format!(
            "its JPEG 2000 data has {n} components; one sample per pixel is read"
        ));
    }
    let (s, xr, yr) = (
        *d.get(42).ok_or_else(cut)?,
        *d.get(43).ok_or_else(cut)?,
        *d.get(44).ok_or_else(cut)?,
    );
    let bits = (s & 0x7F) as u16 + 1;
    if bits > l.bits || (xr, yr) != (1, 1) {
        return Err(format!(
            "its JPEG 2000 component has {bits}-bit samples at 1/{xr} × 1/{yr} resolution, but BitsAllocated is {} at full resolution",
            l.bits
        ));
    }
    if tx == 0 || ty == 0 || tx0 > x0 || ty0 > y0 {
        return Err("its JPEG 2000 tiles do not cover the image".into());
    }
    let tiles =
        (x.saturating_sub(tx0).div_ceil(tx)).saturating_mul(y.saturating_sub(ty0).div_ceil(ty));
    if tiles > MAX_TILES {
        return Err(format!(
            "its JPEG 2000 data is cut into {tiles} tiles, more than the {MAX_TILES} read"
        ));
    }
    // The marker segments after SIZ, up to the first tile: COD's wavelet is its 14th byte.
    let mut at = 4 + be16(d, 4).ok_or_else(cut)?;
    while let (Some(m), Some(len)) = (be16(d, at), be16(d, at + 2)) {
        match m {
            0xFF52 => return Ok(d.get(at + 13) == Some(&0)),
            0xFF90 => break,
            _ => at += 2 + len,
        }
    }
    Ok(false)
}

/// Most tiles a JPEG 2000 frame may be cut into.
const MAX_TILES: u64 = 4096;

/// The codestream of JPEG 2000 data: itself, or the `jp2c` box of a JP2 file (which DICOM
/// does not allow, but some writers use).
fn codestream(d: &[u8]) -> Result<&[u8], String> {
    const JP2: [u8; 12] = [0, 0, 0, 12, b'j', b'P', b' ', b' ', 13, 10, 0x87, 10];
    if !d.starts_with(&JP2) {
        return Ok(d);
    }
    let mut at = 0usize;
    while let Some(len) = be32(d, at) {
        let kind = d.get(at + 4..at + 8).unwrap_or_default();
        let (head, len) = match len {
            0 => (8, (d.len() - at) as u64),
            1 => (
                16,
                be32(d, at + 8).unwrap_or(0) << 32 | be32(d, at + 12).unwrap_or(0),
            ),
            n => (8, n),
        };
        if len < head || len > (d.len() - at) as u64 {
            break;
        }
        if kind == b"jp2c" {
            return Ok(&d[at + head as usize..at + len as usize]);
        }
        at += len as usize;
    }
    Err("its JP2 data has no codestream box".into())
}

/// An RLE frame's header (PS3.5 G.5) must list one segment for each byte of a sample, in
/// order within the frame, and each segment must decode (PackBits) to one byte for every
/// pixel, give or take the padding of a last run.
fn check_rle(d: &[u8], l: &Layout) -> Result<(), String> {
    if d.len() < 64 {
        return Err(format!(
            "its RLE data is {} bytes, shorter than its 64-byte header (truncated)",
            d.len()
        ));
    }
    let word = |i: usize| u32::from_le_bytes(d[4 * i..4 * i + 4].try_into().expect("4 bytes"));
    let n = word(0) as usize;
    let want = l.bits as usize / 8;
    if n != want {
        return Err(format!(
            "its RLE data has {n} segments, but one sample of {} bits has {want}",
            l.bits
        ));
    }
    let mut ends: Vec<usize> = (1..=n).map(|i| word(i) as usize).collect();
    ends.push(d.len());
    if ends[0] != 64 || ends.windows(2).any(|w| w[0] >= w[1]) {
        return Err(format!(
            "its RLE segment offsets {:?} do not increase from 64 within its {} bytes",
            &ends[..n],
            d.len()
        ));
    }
    let pixels = l.rows as u64 * l.columns as u64;
    for (i, w) in ends.windows(2).enumerate() {
        let got = packbits_len(&d[w[0]..w[1]]);
        if got < pixels || got > pixels + 128 {
            return Err(format!(
                "its RLE segment {} decodes to {got} bytes, but {} rows × {} columns need {pixels}",
                i + 1,
                l.rows,
                l.columns
            ));
        }
    }
    Ok(())
}

/// How many bytes a PackBits segment decodes to, as the registry's RLE codec reads it (a
/// literal run cut by the segment's end gives the bytes there are).
fn packbits_len(s: &[u8]) -> u64 {
    let (mut at, mut n) = (0usize, 0u64);
    while let Some(&h) = s.get(at) {
        let h = h as i8;
        at += 1;
        if h >= 0 {
            let run = (h as usize + 1).min(s.len() - at);
            (n, at) = (n + run as u64, at + run);
        } else if h != -128 {
            if at >= s.len() {
                break;
            }
            (n, at) = (n + (1 - h as i64) as u64, at + 1);
        }
    }
    n
}

/// One frame as the registry's codecs ask for it: the slice's header attributes, and its
/// data as the one fragment of a one-frame object.
struct OneFrame<'a> {
    uid: &'static str,
    rows: u16,
    columns: u16,
    bits: u16,
    stored: u16,
    photometric: &'a str,
    data: &'a [u8],
}

impl PixelDataObject for OneFrame<'_> {
    fn transfer_syntax_uid(&self) -> &str {
        self.uid
    }
    fn rows(&self) -> Option<u16> {
        Some(self.rows)
    }
    fn cols(&self) -> Option<u16> {
        Some(self.columns)
    }
    fn samples_per_pixel(&self) -> Option<u16> {
        Some(1)
    }
    fn bits_allocated(&self) -> Option<u16> {
        Some(self.bits)
    }
    fn bits_stored(&self) -> Option<u16> {
        Some(self.stored)
    }
    fn photometric_interpretation(&self) -> Option<&str> {
        Some(self.photometric)
    }
    fn number_of_frames(&self) -> Option<u32> {
        Some(1)
    }
    fn number_of_fragments(&self) -> Option<u32> {
        Some(1)
    }
    fn fragment(&self, fragment: usize) -> Option<Cow<'_, [u8]>> {
        (fragment == 0).then_some(Cow::Borrowed(self.data))
    }
    fn offset_table(&self) -> Option<Cow<'_, [u32]>> {
        Some(Cow::Borrowed(&[]))
    }
    fn raw_pixel_data(&self) -> Option<RawPixelData> {
        Some(RawPixelData {
            fragments: C::from_vec(vec![self.data.to_vec()]),
            offset_table: C::new(),
        })
    }
}
