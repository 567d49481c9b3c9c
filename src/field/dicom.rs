//! DICOM series, what every CT and MRI scanner writes: a directory of files, one slice each, or
//! one multi-frame file (an enhanced CT or MR object, its frames' planes in the per-frame
//! functional groups). The files are parsed by the `dicom-object` crate; the slices are checked,
//! stacked and decoded here into one [`Volume`].
//!
//! The world frame is DICOM's patient coordinate system (LPS, millimetres) taken as it is, as
//! the other readers keep their files' coordinates (NIfTI's RAS, NRRD's and MetaImage's LPS):
//! nothing is converted, so a scene's camera and primitives are in the scanner's millimetres.
//! A slice's pixels run along `ImageOrientationPatient`'s row direction (index axis 0, columns,
//! `PixelSpacing[1]` apart) and column direction (axis 1, rows, `PixelSpacing[0]` apart); the
//! slices are ordered along their normal (the cross product of the two) by
//! `ImagePositionPatient`, and their step is the difference of consecutive positions, never
//! `SliceThickness` (which is the thickness of the slab each slice images, not its distance to
//! the next). The stack's frame goes through `orient`: the axial, coronal and sagittal series
//! of an ordinary scanner become axis-aligned grids; oblique series and a tilted gantry's
//! sheared stacks keep their matrix. `RescaleSlope` and `RescaleIntercept` (per slice, as CT
//! writes them) are applied, so CT samples are Hounsfield units.
//!
//! Read: in a directory, the files directly in it (subdirectories are not searched) that are
//! DICOM files (the `DICM` code after the 128-byte preamble; other files, such as a README or a
//! thumbnail, are passed over, as are a DICOMDIR and DICOM objects that hold no image); one
//! series of them, the only one or the one the field's `series` key names; monochrome images of
//! one sample per pixel, 8, 16 or 32 bits allocated, signed or unsigned, the low `BitsStored`
//! bits (the others may hold overlays); implicit VR little endian, explicit VR little endian
//! and explicit VR big endian; and the compressed syntaxes whose codecs are built (the
//! `encapsulated` module: JPEG baseline and extended at 8 bits, JPEG lossless, JPEG 2000, RLE
//! lossless; 8 or 16 bits allocated), decoded frame by frame into the same samples. Lossy
//! pixel data (a JPEG DCT syntax, JPEG 2000's irreversible wavelet, or a file whose
//! `LossyImageCompression` is `01`) is read, with one warning on stderr for the series.
//!
//! Refused, with a message naming the file or directory: no DICOM images at all, several
//! series without `series` (the message lists them), a single slice, slices that are not
//! parallel, two slices at one position (for a multi-frame file whose frames have no
//! positions of their own, such as a time series, the message says so), slices off the line
//! through the first and the last, uneven spacing and missing slices (a gap), slices of
//! different sizes or encodings, colour images, other bit depths, the transfer syntaxes no
//! codec is built for (named, with those read: JPEG-LS, high-throughput JPEG 2000, JPEG XL,
//! deflate), compressed frames that do not decode or whose own header disagrees with the
//! DICOM header (size, components, bit depth), pixel data shorter or longer than the image, a
//! DICOM file that does not parse, and a volume over the memory budget (weighed on the
//! headers, before any pixel is read or decoded).
//!
//! Invariants: every element length a file states is checked against the bytes the file has
//! (walking its sequences and items, and the fragments of encapsulated pixel data) before the
//! parser, which reserves what a length says, reads it; every slice's geometry is checked
//! before any pixel data is read; the output is reserved once, for the sample count the
//! headers give, after it is weighed against the budget; a file's pixel data is read once for
//! each run of its frames in the stack (once in all, but for a directory that interleaves the
//! frames of several multi-frame files); a compressed frame is decoded only once its own
//! header matches the slice's, and what it decodes to is checked against Rows × Columns ×
//! BitsAllocated before it is copied.

mod encapsulated;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use dicom_object::mem::InMemElement;
use dicom_object::{DefaultDicomObject, FileMetaTable, InMemDicomObject, OpenFileOptions, Tag};
use glam::DVec3;

use self::encapsulated::Codec;
use super::Volume;
use super::decode::clip;
use super::orient::{self, FileFrame, reorient};
use super::volume::{check_dims, regular_file};
use crate::error::{Error, Result};

const PIXEL_DATA: Tag = Tag(0x7FE0, 0x0010);
const MODALITY: Tag = Tag(0x0008, 0x0060);
const SERIES_DESCRIPTION: Tag = Tag(0x0008, 0x103E);
const SERIES_UID: Tag = Tag(0x0020, 0x000E);
const POSITION: Tag = Tag(0x0020, 0x0032);
const ORIENTATION: Tag = Tag(0x0020, 0x0037);
const SAMPLES_PER_PIXEL: Tag = Tag(0x0028, 0x0002);
const PHOTOMETRIC: Tag = Tag(0x0028, 0x0004);
const NUMBER_OF_FRAMES: Tag = Tag(0x0028, 0x0008);
const ROWS: Tag = Tag(0x0028, 0x0010);
const COLUMNS: Tag = Tag(0x0028, 0x0011);
const PIXEL_SPACING: Tag = Tag(0x0028, 0x0030);
const BITS_ALLOCATED: Tag = Tag(0x0028, 0x0100);
const BITS_STORED: Tag = Tag(0x0028, 0x0101);
const HIGH_BIT: Tag = Tag(0x0028, 0x0102);
const PIXEL_REPRESENTATION: Tag = Tag(0x0028, 0x0103);
const INTERCEPT: Tag = Tag(0x0028, 0x1052);
const LOSSY: Tag = Tag(0x0028, 0x2110);
const SLOPE: Tag = Tag(0x0028, 0x1053);
/// The functional groups of a multi-frame object, and the ones the stack needs.
const SHARED_GROUPS: Tag = Tag(0x5200, 0x9229);
const PER_FRAME_GROUPS: Tag = Tag(0x5200, 0x9230);
const PLANE_POSITION: Tag = Tag(0x0020, 0x9113);
const PLANE_ORIENTATION: Tag = Tag(0x0020, 0x9116);
const PIXEL_MEASURES: Tag = Tag(0x0028, 0x9110);
const VALUE_TRANSFORM: Tag = Tag(0x0028, 0x9145);

/// The Media Storage SOP Class of a DICOMDIR, the index of a file set: not a slice.
const DICOMDIR: &str = "1.2.840.10008.1.3.10";

/// The transfer syntaxes read, the uncompressed ones, whose pixel data is the samples as they
/// are: UID, name, whether the VR is explicit, whether big-endian.
const READ: [(&str, &str, bool, bool); 3] = [
    (
        "1.2.840.10008.1.2",
        "implicit VR little endian",
        false,
        false,
    ),
    (
        "1.2.840.10008.1.2.1",
        "explicit VR little endian",
        true,
        false,
    ),
    ("1.2.840.10008.1.2.2", "explicit VR big endian", true, true),
];

/// The names of the compressed syntaxes that are not read, for the message that refuses them:
/// no pure-Rust decoder for JPEG-LS, high-throughput JPEG 2000 and JPEG XL is built, and a
/// deflated data set would need its own length walk.
const REFUSED: [(&str, &str); 9] = [
    (
        "1.2.840.10008.1.2.1.99",
        "deflated explicit VR little endian",
    ),
    ("1.2.840.10008.1.2.4.80", "JPEG-LS lossless"),
    ("1.2.840.10008.1.2.4.81", "JPEG-LS near-lossless"),
    (
        "1.2.840.10008.1.2.4.201",
        "high-throughput JPEG 2000 lossless",
    ),
    (
        "1.2.840.10008.1.2.4.202",
        "high-throughput JPEG 2000 lossless, RPCL",
    ),
    ("1.2.840.10008.1.2.4.203", "high-throughput JPEG 2000"),
    ("1.2.840.10008.1.2.4.110", "JPEG XL lossless"),
    ("1.2.840.10008.1.2.4.112", "JPEG XL"),
    ("1.2.840.10008.1.2.8.1", "deflated image frame compression"),
];

/// How far two slices' direction cosines may differ and still count as parallel: DICOM writes
/// them in decimal, often to 6 places.
const PARALLEL: f64 = 1e-4;
/// How far a step between slices may differ from the stack's, as a fraction of it, and still
/// count as even: positions are decimal too.
const EVEN: f64 = 1e-2;
/// How far a slice may lie off the line through the first and the last, as a fraction of a
/// step.
const LINE: f64 = 0.1;

/// A file's error: its name first, as every reader's messages have it.
fn bad(file: &Path, msg: impl std::fmt::Display) -> Error {
    Error::Usage(format!("{}: {msg}", file.display()))
}

/// A DICOM image's header (everything before its pixel data), with the file it is in.
struct Part {
    file: PathBuf,
    head: DefaultDicomObject,
    big_endian: bool,
    /// The codec of compressed pixel data; `None` for the samples as they are.
    codec: Option<&'static Codec>,
}

/// How a series' pixels are stored; every slice must share it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Layout {
    rows: u32,
    columns: u32,
    bits: u16,
    stored: u16,
    signed: bool,
    big_endian: bool,
}

impl Layout {
    fn frame_bytes(&self) -> u64 {
        self.rows as u64 * self.columns as u64 * (self.bits / 8) as u64
    }
}

/// One slice: a single-frame file's image, or one frame of a multi-frame file.
struct Slice {
    /// Which part (file) it is in, and which frame of it.
    part: usize,
    frame: usize,
    position: DVec3,
    /// The directions of a row (increasing column index) and of a column (increasing row).
    orientation: [DVec3; 2],
    /// `PixelSpacing`: between rows, then between columns.
    spacing: [f64; 2],
    slope: f64,
    intercept: f64,
    /// Whether its position is a frame's own (in its per-frame functional group), not the
    /// file's or the shared groups'.
    own_position: bool,
}

/// Whether `path` should be read as DICOM: a directory (a series), a `.dcm` or `.dicom` file,
/// or a file whose preamble is followed by DICOM's code.
pub fn is_dicom(path: &Path) -> bool {
    if path.is_dir() {
        return true;
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    matches!(ext.as_deref(), Some("dcm" | "dicom")) || has_magic(path)
}

/// Whether `path` is a regular file with `DICM` after its 128-byte preamble.
fn has_magic(path: &Path) -> bool {
    let mut head = [0u8; 132];
    path.is_file()
        && File::open(path)
            .and_then(|mut f| f.read_exact(&mut head))
            .is_ok()
        && &head[128..] == b"DICM"
}

/// Reads the series in the directory `path` (the one named `series`, when given), or the frames
/// of the multi-frame file `path`. `max_bytes` bounds the f32 samples that may be allocated.
pub fn read_dicom(path: &Path, series: Option<&str>, max_bytes: u64) -> Result<Volume> {
    let parts = if std::fs::metadata(path).is_ok_and(|m| m.is_dir()) {
        let parts = scan(path)?;
        pick(path, parts, series)?
    } else {
        regular_file(path, "a DICOM file or a directory of them")?;
        let part = header(path)?.ok_or_else(|| {
            bad(path, "is not a DICOM image (no DICM code after the 128-byte preamble, or a DICOMDIR, or no Rows)")
        })?;
        if let Some(want) = series {
            let uid = text(&part.head, SERIES_UID);
            if uid != want {
                return Err(bad(
                    path,
                    format!(
                        "is of series '{}', not '{}' as the field's series key says",
                        clip(&uid),
                        clip(want)
                    ),
                ));
            }
        }
        vec![part]
    };
    let layout = layout(&parts)?;
    let mut slices = Vec::new();
    for (i, p) in parts.iter().enumerate() {
        slices.extend(slices_of(i, p).map_err(|m| bad(&p.file, m))?);
    }
    let whole = if parts.len() == 1 {
        &parts[0].file
    } else {
        path
    };
    let frame = stack(&mut slices, &parts, whole)?;
    let dims = [
        layout.columns as u64,
        layout.rows as u64,
        slices.len() as u64,
    ];
    let (dims, count) = check_dims(dims, max_bytes).map_err(|m| bad(whole, m))?;
    // Checked before any pixel is read: the geometry is the headers'.
    orient::check(&frame).map_err(|m| bad(whole, m))?;
    let mut data = Vec::with_capacity(count);
    let mut loaded: Option<(usize, Pixels)> = None;
    let mut lossy = None;
    for s in &slices {
        let part = &parts[s.part];
        if loaded.as_ref().is_none_or(|(i, _)| *i != s.part) {
            loaded = Some((s.part, pixel_data(part, &layout)?));
        }
        let (_, pixels) = loaded.as_ref().expect("loaded just above");
        if text(&part.head, LOSSY) == "01" {
            lossy = Some("LossyImageCompression 01");
        }
        match pixels {
            Pixels::Native(bytes) => {
                let n = layout.frame_bytes() as usize;
                decode(
                    &bytes[s.frame * n..(s.frame + 1) * n],
                    &layout,
                    s,
                    &mut data,
                );
            }
            Pixels::Frames(codec, frames) => {
                let frame = &frames[s.frame];
                let photometric = text(&part.head, PHOTOMETRIC);
                let bytes = encapsulated::decode(codec, &layout, &photometric, frame, s.frame)
                    .map_err(|m| bad(&part.file, m))?;
                if codec.lossy
                    || codec.kind == encapsulated::Kind::Jpeg2000
                        && encapsulated::jpeg2000_is_lossy(frame, &layout)
                {
                    lossy = Some(codec.name);
                }
                // Decoded frames are little-endian, as `layout` has it for compressed parts.
                decode(&bytes, &layout, s, &mut data);
            }
        }
    }
    // Read all the same (a lossy series is still the scan), but said: an isosurface through
    // lossy samples is where the codec's approximation puts it. Lossy: a syntax that always
    // is, JPEG 2000's irreversible wavelet, or a file that says its image was compressed
    // lossily (at any time, as an uncompressed copy of a lossy one does).
    if let Some(why) = lossy {
        eprintln!(
            "isocast: warning: {}: its pixel data has been compressed lossily ({why}): the samples are the decoder's approximation of the scanner's",
            whole.display()
        );
    }
    debug_assert_eq!(data.len(), count);
    reorient(dims, data, &frame).map_err(|m| bad(whole, m))
}

/// The DICOM images directly in `dir`, in name order.
fn scan(dir: &Path) -> Result<Vec<Part>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files = Vec::new();
    for e in entries {
        let e = e.map_err(|e| Error::io(dir, e))?;
        // Symbolic links are followed; directories, devices and pipes are not slices.
        if std::fs::metadata(e.path()).is_ok_and(|m| m.is_file()) {
            files.push(e.path());
        }
    }
    files.sort();
    let mut parts = Vec::new();
    let files_there = files.len();
    for f in files {
        if let Some(p) = header(&f)? {
            parts.push(p);
        }
    }
    if parts.is_empty() {
        return Err(bad(
            dir,
            format!(
                "holds no DICOM images: none of its {files_there} files is a DICOM file (DICM after a 128-byte preamble) with an image (Rows and Columns), a DICOMDIR aside; subdirectories are not searched: name the directory of the series itself"
            ),
        ));
    }
    Ok(parts)
}

/// The header of the DICOM image in `file`; `None` for a file that is not DICOM, a DICOMDIR
/// and an object without an image. A DICOM file that does not parse, or whose pixel data is
/// compressed, is refused here, before any slice is decoded.
fn header(file: &Path) -> Result<Option<Part>> {
    if !has_magic(file) {
        return Ok(None);
    }
    // The parser reserves what each element's length says before it reads the value: every
    // length is checked against the bytes the file has first, the file meta group's (always
    // explicit VR little endian) before it is parsed, the data set's once its syntax is known.
    let meta_end = Lengths::open(file, true, false)?.walk_group_2()?;
    let mut r = BufReader::new(File::open(file).map_err(|e| Error::io(file, e))?);
    r.read_exact(&mut [0u8; 128])
        .map_err(|e| Error::io(file, e))?;
    let meta = FileMetaTable::from_reader(&mut r)
        .map_err(|e| bad(file, format!("bad DICOM file meta information: {e}")))?;
    if meta.media_storage_sop_class_uid() == DICOMDIR {
        return Ok(None);
    }
    let syntax = meta.transfer_syntax();
    let codec = encapsulated::codec(syntax);
    let (explicit, big_endian) = match READ.iter().find(|(uid, ..)| *uid == syntax) {
        Some(&(_, _, explicit, big_endian)) => (explicit, big_endian),
        // Compressed syntaxes are all explicit VR little endian.
        None if codec.is_some() => (true, false),
        None => {
            let name = REFUSED
                .iter()
                .find(|(uid, _)| *uid == syntax)
                .map_or("not one this reader knows", |(_, n)| n);
            let read: Vec<_> = READ
                .iter()
                .map(|(_, n, ..)| *n)
                .chain(encapsulated::CODECS.iter().map(|c| c.name))
                .collect();
            return Err(bad(
                file,
                format!(
                    "its transfer syntax is {} ({name}), which is not read; these are: {}",
                    clip(syntax),
                    read.join(", ")
                ),
            ));
        }
    };
    Lengths::open(file, explicit, big_endian)?.walk_data_set(meta_end)?;
    let head = OpenFileOptions::new()
        .read_until(PIXEL_DATA)
        .open_file(file)
        .map_err(|e| bad(file, format!("is not a DICOM file that can be read: {e}")))?;
    if head.get(ROWS).is_none() {
        return Ok(None);
    }
    Ok(Some(Part {
        file: file.to_path_buf(),
        head,
        big_endian,
        codec,
    }))
}

/// Most levels of sequences within sequences walked (real files nest a few).
const MAX_NESTING: u32 = 16;

/// The element lengths of a DICOM file, walked without reading a value: each defined length
/// must fit in what is left of its file (or of the item it is in), and every sequence's items
/// are walked in turn.
struct Lengths<'a> {
    file: &'a Path,
    r: BufReader<File>,
    /// Where `r` is, and the file's length.
    at: u64,
    len: u64,
    explicit: bool,
    big: bool,
}

/// An element's tag, its VR where the syntax is explicit, and its length (`None`: undefined).
struct ElementHeader {
    tag: (u16, u16),
    vr: [u8; 2],
    length: Option<u32>,
}

impl<'a> Lengths<'a> {
    fn open(file: &'a Path, explicit: bool, big: bool) -> Result<Lengths<'a>> {
        let f = File::open(file).map_err(|e| Error::io(file, e))?;
        let len = f.metadata().map_err(|e| Error::io(file, e))?.len();
        Ok(Lengths {
            file,
            r: BufReader::new(f),
            at: 0,
            len,
            explicit,
            big,
        })
    }

    fn bytes<const N: usize>(&mut self) -> Result<[u8; N]> {
        let mut b = [0u8; N];
        self.r.read_exact(&mut b).map_err(|_| {
            bad(
                self.file,
                format!(
                    "ends within an element header at byte {} (truncated)",
                    self.at
                ),
            )
        })?;
        self.at += N as u64;
        Ok(b)
    }

    fn u16(&mut self, big: bool) -> Result<u16> {
        let b = self.bytes::<2>()?;
        Ok(if big {
            u16::from_be_bytes(b)
        } else {
            u16::from_le_bytes(b)
        })
    }

    fn u32(&mut self, big: bool) -> Result<u32> {
        let b = self.bytes::<4>()?;
        Ok(if big {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        })
    }

    fn skip(&mut self, n: u64) -> Result<()> {
        self.r
            .seek_relative(n as i64)
            .map_err(|e| Error::io(self.file, e))?;
        self.at += n;
        Ok(())
    }

    /// The next element's header; group 2 is always explicit VR little endian.
    fn header(&mut self, group_2: bool) -> Result<ElementHeader> {
        let big = self.big && !group_2;
        let tag = (self.u16(big)?, self.u16(big)?);
        let explicit = (self.explicit || group_2) && tag.0 != 0xFFFE;
        let (vr, length) = if explicit {
            let vr = self.bytes::<2>()?;
            // The VRs whose length takes 4 bytes, after 2 reserved ones.
            let long = [
                b"OB", b"OD", b"OF", b"OL", b"OV", b"OW", b"SQ", b"SV", b"UC", b"UN", b"UR", b"UT",
                b"UV",
            ];
            let length = if long.contains(&&vr) {
                self.skip(2)?;
                self.u32(big)?
            } else {
                self.u16(big)? as u32
            };
            (vr, length)
        } else {
            ([0; 2], self.u32(big)?)
        };
        Ok(ElementHeader {
            tag,
            vr,
            length: (length != u32::MAX).then_some(length),
        })
    }

    /// Passes an element's value of `length` bytes, which must end by `end`; walks the elements
    /// of an item and the items of a sequence (a value of VR SQ, or in implicit VR one that
    /// starts with an item).
    fn value(&mut self, h: &ElementHeader, length: u32, end: u64, depth: u32) -> Result<()> {
        let (g, e) = h.tag;
        let left = end.saturating_sub(self.at);
        if length as u64 > left {
            return Err(bad(
                self.file,
                format!(
                    "element ({g:04X},{e:04X}) at byte {} says it holds {length} bytes, more than the {left} left (truncated or corrupt)",
                    self.at
                ),
            ));
        }
        let stop = self.at + length as u64;
        // An item holds elements, a sequence holds items: both are walked.
        let inside = if h.tag == (0xFFFE, 0xE000) {
            true
        } else if self.explicit {
            &h.vr == b"SQ"
        } else {
            let item = self.item_tag();
            length >= 8 && self.r.fill_buf().is_ok_and(|b| b.starts_with(&item))
        };
        if inside {
            while self.at < stop {
                self.element(stop, depth + 1)?;
            }
        }
        self.skip(stop - self.at)
    }

    /// The bytes of the item tag (FFFE,E000) in the data set's byte order.
    fn item_tag(&self) -> [u8; 4] {
        if self.big {
            [0xFF, 0xFE, 0xE0, 0x00]
        } else {
            [0xFE, 0xFF, 0x00, 0xE0]
        }
    }

    /// Walks one element (or item, or delimiter) that must end by `end`; returns its tag.
    fn element(&mut self, end: u64, depth: u32) -> Result<(u16, u16)> {
        if depth > MAX_NESTING {
            return Err(bad(
                self.file,
                format!("nests sequences deeper than {MAX_NESTING} levels"),
            ));
        }
        let h = self.header(false)?;
        match h.length {
            Some(n) => self.value(&h, n, end, depth)?,
            None if h.tag == (PIXEL_DATA.0, PIXEL_DATA.1) => self.fragments(end)?,
            // An undefined length: a sequence, an item or encapsulated pixel data, walked to
            // its delimiter.
            None => loop {
                if self.at >= end {
                    return Err(bad(
                        self.file,
                        format!(
                            "element ({:04X},{:04X}) of undefined length has no delimiter (truncated)",
                            h.tag.0, h.tag.1
                        ),
                    ));
                }
                if matches!(self.element(end, depth + 1)?, (0xFFFE, 0xE00D | 0xE0DD)) {
                    break;
                }
            },
        }
        Ok(h.tag)
    }

    /// Walks encapsulated pixel data to its sequence delimiter: items of defined length (the
    /// offset table, then the fragments), whose bytes are not elements.
    fn fragments(&mut self, end: u64) -> Result<()> {
        loop {
            let at = self.at;
            if at >= end {
                return Err(bad(
                    self.file,
                    "its encapsulated pixel data has no sequence delimiter (truncated)",
                ));
            }
            let h = self.header(false)?;
            match (h.tag, h.length) {
                ((0xFFFE, 0xE0DD), _) => return Ok(()),
                ((0xFFFE, 0xE000), Some(n)) => {
                    let left = end.saturating_sub(self.at);
                    if n as u64 > left {
                        return Err(bad(
                            self.file,
                            format!(
                                "the pixel data fragment at byte {at} says it holds {n} bytes, more than the {left} left (truncated or corrupt)"
                            ),
                        ));
                    }
                    self.skip(n as u64)?;
                }
                ((g, e), _) => {
                    return Err(bad(
                        self.file,
                        format!(
                            "its encapsulated pixel data holds ({g:04X},{e:04X}) at byte {at} where a fragment (an item of defined length) or the delimiter belongs"
                        ),
                    ));
                }
            }
        }
    }

    /// Walks the file meta group after the preamble and `DICM`; returns where the data set
    /// starts.
    fn walk_group_2(mut self) -> Result<u64> {
        self.skip(132)?;
        loop {
            let start = self.at;
            if start + 8 > self.len {
                return Ok(start);
            }
            let h = self.header(true)?;
            if h.tag.0 != 0x0002 {
                return Ok(start);
            }
            let length = h
                .length
                .ok_or_else(|| bad(self.file, "a file meta element has an undefined length"))?;
            self.value(&h, length, self.len, 0)?;
        }
    }

    /// Walks the data set from `start` to the end of the file.
    fn walk_data_set(mut self, start: u64) -> Result<()> {
        self.skip(start)?;
        while self.at < self.len {
            self.element(self.len, 0)?;
        }
        Ok(())
    }
}

/// A text attribute, trimmed (DICOM pads to even lengths with spaces or NULs); empty if absent.
fn text(obj: &InMemDicomObject, tag: Tag) -> String {
    obj.get(tag)
        .and_then(|e| e.to_str().ok())
        .map(|s| {
            s.trim_matches(|c: char| c.is_whitespace() || c == '\0')
                .to_string()
        })
        .unwrap_or_default()
}

/// The parts of one series: the only one in the directory, or the one `series` names.
fn pick(dir: &Path, parts: Vec<Part>, series: Option<&str>) -> Result<Vec<Part>> {
    let mut by_uid: BTreeMap<String, Vec<Part>> = BTreeMap::new();
    for p in parts {
        by_uid.entry(text(&p.head, SERIES_UID)).or_default().push(p);
    }
    let list = || {
        let each: Vec<String> = by_uid
            .iter()
            .map(|(uid, ps)| {
                let h = &ps[0].head;
                let what = [text(h, MODALITY), text(h, SERIES_DESCRIPTION)]
                    .into_iter()
                    .filter(|s| !s.is_empty())
                    .map(|s| clip(&s))
                    .collect::<Vec<_>>()
                    .join(" ");
                let n = ps.len();
                format!(
                    "'{}' ({n} file{}{}{what})",
                    clip(uid),
                    if n == 1 { "" } else { "s" },
                    if what.is_empty() { "" } else { ", " }
                )
            })
            .collect();
        each.join(", ")
    };
    match series {
        Some(want) => {
            if !by_uid.contains_key(want) {
                return Err(bad(
                    dir,
                    format!(
                        "holds no series '{}' (the field's series key); it holds {}",
                        clip(want),
                        list()
                    ),
                ));
            }
            Ok(by_uid.remove(want).expect("the key is there"))
        }
        None if by_uid.len() > 1 => Err(bad(
            dir,
            format!(
                "holds {} series: pick one with series = \"UID\" in the field; they are {}",
                by_uid.len(),
                list()
            ),
        )),
        None => Ok(by_uid.into_values().next().expect("one series")),
    }
}

/// An unsigned whole-number attribute of `obj` that must be there.
fn count(obj: &InMemDicomObject, tag: Tag, name: &str) -> std::result::Result<u32, String> {
    let e = obj.get(tag).ok_or_else(|| format!("has no {name}"))?;
    e.to_int::<u32>()
        .map_err(|_| format!("{name}: expected a whole number"))
}

/// The series' pixel layout, which every part must share and this reader must decode.
fn layout(parts: &[Part]) -> Result<Layout> {
    let of = |p: &Part| -> std::result::Result<Layout, String> {
        let h = &p.head;
        let samples = match h.get(SAMPLES_PER_PIXEL) {
            None => 1,
            Some(_) => count(h, SAMPLES_PER_PIXEL, "SamplesPerPixel")?,
        };
        let photometric = text(h, PHOTOMETRIC);
        if samples != 1 || !(photometric.is_empty() || photometric.starts_with("MONOCHROME")) {
            return Err(format!(
                "is a colour image ({}, {samples} sample{} per pixel); one sample per pixel (MONOCHROME1 or MONOCHROME2) is read",
                clip(&photometric),
                if samples == 1 { "" } else { "s" }
            ));
        }
        let bits = count(h, BITS_ALLOCATED, "BitsAllocated")?;
        if ![8, 16, 32].contains(&bits) {
            return Err(format!("BitsAllocated is {bits}; 8, 16 or 32 are read"));
        }
        let stored = match h.get(BITS_STORED) {
            None => bits,
            Some(_) => count(h, BITS_STORED, "BitsStored")?,
        };
        if !(1..=bits).contains(&stored) {
            return Err(format!(
                "BitsStored {stored} does not fit BitsAllocated {bits}"
            ));
        }
        if h.get(HIGH_BIT).is_some() && count(h, HIGH_BIT, "HighBit")? != stored - 1 {
            return Err(format!(
                "HighBit is not BitsStored − 1 ({}); only samples in the low bits are read",
                stored - 1
            ));
        }
        let signed = match h.get(PIXEL_REPRESENTATION) {
            None => false,
            Some(_) => match count(h, PIXEL_REPRESENTATION, "PixelRepresentation")? {
                0 => false,
                1 => true,
                n => {
                    return Err(format!(
                        "PixelRepresentation {n}: expected 0 (unsigned) or 1 (signed)"
                    ));
                }
            },
        };
        Ok(Layout {
            rows: count(h, ROWS, "Rows")?,
            columns: count(h, COLUMNS, "Columns")?,
            bits: bits as u16,
            stored: stored as u16,
            signed,
            big_endian: p.big_endian,
        })
    };
    let first = of(&parts[0]).map_err(|m| bad(&parts[0].file, m))?;
    for p in &parts[1..] {
        let l = of(p).map_err(|m| bad(&p.file, m))?;
        if (l.rows, l.columns) != (first.rows, first.columns) {
            return Err(bad(
                &p.file,
                format!(
                    "has {} rows of {} pixels, but {} has {} of {}: the slices of a series have one size",
                    l.rows,
                    l.columns,
                    parts[0].file.display(),
                    first.rows,
                    first.columns
                ),
            ));
        }
        if l != first {
            return Err(bad(
                &p.file,
                format!(
                    "stores its pixels otherwise than {} ({} bits allocated, {} stored, {}, {} endian, against {}, {}, {}, {}): the slices of a series share one encoding",
                    parts[0].file.display(),
                    l.bits,
                    l.stored,
                    if l.signed { "signed" } else { "unsigned" },
                    if l.big_endian { "big" } else { "little" },
                    first.bits,
                    first.stored,
                    if first.signed { "signed" } else { "unsigned" },
                    if first.big_endian { "big" } else { "little" },
                ),
            ));
        }
    }
    Ok(first)
}

/// The element `tag` for frame `frame` of a multi-frame object: inside the functional group
/// `group` of that frame, else of the shared groups; else (and for a single-frame object) at
/// the top level.
fn attribute<'a>(
    obj: &'a InMemDicomObject,
    frame: Option<usize>,
    group: Tag,
    tag: Tag,
) -> Option<&'a InMemElement> {
    let item = |seq: Tag, i: usize| obj.get(seq)?.items()?.get(i);
    let in_group =
        |groups: Option<&'a InMemDicomObject>| groups?.get(group)?.items()?.first()?.get(tag);
    frame
        .and_then(|f| in_group(item(PER_FRAME_GROUPS, f)))
        .or_else(|| frame.and_then(|_| in_group(item(SHARED_GROUPS, 0))))
        .or_else(|| obj.get(tag))
}

/// `n` finite numbers of the element, or why not.
fn numbers(
    e: Option<&InMemElement>,
    n: usize,
    name: &str,
) -> std::result::Result<Vec<f64>, String> {
    let e = e.ok_or_else(|| format!("has no {name}"))?;
    let v = e
        .to_multi_float64()
        .map_err(|_| format!("{name}: expected {n} numbers"))?;
    if v.len() != n || !v.iter().all(|x| x.is_finite()) {
        return Err(format!("{name}: expected {n} finite numbers, found {v:?}"));
    }
    Ok(v)
}

/// The slices of part `i`: its frames, each with its plane and rescaling.
fn slices_of(i: usize, p: &Part) -> std::result::Result<Vec<Slice>, String> {
    let h = &p.head;
    let frames = match h.get(NUMBER_OF_FRAMES) {
        None => 1,
        Some(_) => count(h, NUMBER_OF_FRAMES, "NumberOfFrames")?,
    };
    if frames == 0 || frames > super::MAX_DIM {
        return Err(format!(
            "NumberOfFrames {frames}: expected 1 to {}",
            super::MAX_DIM
        ));
    }
    let multi = (frames > 1).then_some(());
    (0..frames as usize)
        .map(|f| {
            let at = multi.map(|_| f);
            let get = |group, tag| attribute(h, at, group, tag);
            let frame = || {
                if multi.is_some() {
                    format!("frame {}: ", f + 1)
                } else {
                    String::new()
                }
            };
            let position = numbers(get(PLANE_POSITION, POSITION), 3, "ImagePositionPatient")
                .map_err(|m| frame() + &m)?;
            let o = numbers(
                get(PLANE_ORIENTATION, ORIENTATION),
                6,
                "ImageOrientationPatient",
            )
            .map_err(|m| frame() + &m)?;
            let (row, column) = (DVec3::new(o[0], o[1], o[2]), DVec3::new(o[3], o[4], o[5]));
            // Direction cosines: unit and at right angles, to the decimals DICOM writes.
            if (row.length() - 1.0).abs() > 1e-3
                || (column.length() - 1.0).abs() > 1e-3
                || row.dot(column).abs() > 1e-3
            {
                return Err(format!(
                    "{}ImageOrientationPatient {o:?} is not two unit directions at right angles",
                    frame()
                ));
            }
            let s = numbers(get(PIXEL_MEASURES, PIXEL_SPACING), 2, "PixelSpacing")
                .map_err(|m| frame() + &m)?;
            if !(s[0] > 0.0 && s[1] > 0.0) {
                return Err(format!(
                    "{}PixelSpacing {s:?}: expected positive numbers",
                    frame()
                ));
            }
            let scale = |tag, name, default| match get(VALUE_TRANSFORM, tag) {
                None => Ok(default),
                Some(e) => numbers(Some(e), 1, name).map(|v| v[0]),
            };
            let own_position = multi.is_some()
                && h.get(PER_FRAME_GROUPS)
                    .and_then(|e| e.items()?.get(f)?.get(PLANE_POSITION))
                    .is_some();
            Ok(Slice {
                own_position,
                part: i,
                frame: f,
                position: DVec3::from_slice(&position),
                orientation: [row.normalize(), column.normalize()],
                spacing: [s[0], s[1]],
                slope: scale(SLOPE, "RescaleSlope", 1.0)?,
                intercept: scale(INTERCEPT, "RescaleIntercept", 0.0)?,
            })
        })
        .collect()
}

/// Orders `slices` along their normal and returns the stack's frame, once they are known to
/// be parallel, of one pixel spacing, and evenly spaced without gaps. `whole` names the
/// series in messages about more than one slice.
fn stack(slices: &mut [Slice], parts: &[Part], whole: &Path) -> Result<FileFrame> {
    let name = |s: &Slice| {
        let file = parts[s.part].file.display();
        if parts.len() == 1 {
            format!("frame {} of {file}", s.frame + 1)
        } else {
            file.to_string()
        }
    };
    if slices.len() < 2 {
        return Err(bad(
            whole,
            "holds one slice; a volume needs at least 2 (a series of one image is a picture, not a volume)",
        ));
    }
    let first = &slices[0];
    for s in &slices[1..] {
        let turn = (0..2)
            .map(|a| {
                (s.orientation[a] - first.orientation[a])
                    .abs()
                    .max_element()
            })
            .fold(0.0, f64::max);
        if turn > PARALLEL {
            return Err(bad(
                whole,
                format!(
                    "its slices are not parallel: {} has rows along {:?} and columns along {:?}, {} along {:?} and {:?}",
                    name(first),
                    first.orientation[0].to_array(),
                    first.orientation[1].to_array(),
                    name(s),
                    s.orientation[0].to_array(),
                    s.orientation[1].to_array()
                ),
            ));
        }
        if s.spacing != first.spacing {
            return Err(bad(
                whole,
                format!(
                    "its slices differ in PixelSpacing: {} has {:?}, {} {:?}",
                    name(first),
                    first.spacing,
                    name(s),
                    s.spacing
                ),
            ));
        }
    }
    let ([row, column], spacing) = (first.orientation, first.spacing);
    let normal = row.cross(column);
    slices.sort_by(|a, b| normal.dot(a.position).total_cmp(&normal.dot(b.position)));
    let along: Vec<f64> = slices.iter().map(|s| normal.dot(s.position)).collect();
    let gaps: Vec<f64> = along.windows(2).map(|w| w[1] - w[0]).collect();
    let least = gaps.iter().copied().fold(f64::INFINITY, f64::min);
    let most = gaps.iter().copied().fold(0.0, f64::max);
    let (k, _) = gaps.iter().enumerate().fold(
        (0, least),
        |(k, m), (i, &g)| if g > m { (i, g) } else { (k, m) },
    );
    // A micrometre: positions are millimetres, written to a few decimals.
    if least <= 1e-3 {
        let i = gaps
            .iter()
            .position(|&g| g == least)
            .expect("the least is one of them");
        let (a, b) = (&slices[i], &slices[i + 1]);
        let why = if parts.len() == 1 && !a.own_position && !b.own_position {
            "its frames carry no positions of their own (no PlanePositionSequence per frame), as a time series' or a cine loop's do not: they are not the slices of a volume"
        } else {
            "two series mixed, or a repeated slice"
        };
        return Err(bad(
            whole,
            format!(
                "two slices lie in one plane, {} mm along the normal: {} and {} ({why})",
                along[i],
                name(a),
                name(b)
            ),
        ));
    }
    if most - least > EVEN * least {
        let missing = (most / least).round();
        let what = if missing >= 2.0 && (most / least - missing).abs() < 0.05 {
            format!(
                "missing slices: a gap of {most} mm where the others are {least} mm apart ({} missing)",
                if missing == 2.0 {
                    "a slice".to_string()
                } else {
                    format!("about {} slices", missing - 1.0)
                }
            )
        } else {
            format!("unevenly spaced slices: from {least} to {most} mm apart")
        };
        return Err(bad(
            whole,
            format!(
                "{what}, the widest between {} and {}",
                name(&slices[k]),
                name(&slices[k + 1])
            ),
        ));
    }
    // The stack's step from its ends: along the normal for an ordinary stack, with an in-plane
    // part for a tilted gantry's sheared one. Each slice must lie on that line.
    let n = slices.len();
    let origin = slices[0].position;
    let step = (slices[n - 1].position - origin) / (n - 1) as f64;
    for (i, s) in slices.iter().enumerate() {
        let off = (s.position - (origin + step * i as f64)).length();
        if off > LINE * step.length() {
            return Err(bad(
                whole,
                format!(
                    "its slices do not lie along one line: {} is {off} mm off the line from the first slice to the last",
                    name(s)
                ),
            ));
        }
    }
    Ok(FileFrame {
        origin,
        axes: [row * spacing[1], column * spacing[0], step],
    })
}

/// A part's pixel data, all its frames: the bytes the file stores them in, or each frame's
/// compressed bytes and their codec.
enum Pixels {
    Native(Vec<u8>),
    Frames(&'static Codec, Vec<Vec<u8>>),
}

/// The pixel data of `part`.
fn pixel_data(part: &Part, l: &Layout) -> Result<Pixels> {
    let file = &part.file;
    let mut obj = OpenFileOptions::new()
        .open_file(file)
        .map_err(|e| bad(file, format!("is not a DICOM file that can be read: {e}")))?;
    let frames = match part.head.get(NUMBER_OF_FRAMES) {
        None => 1,
        Some(_) => {
            count(&part.head, NUMBER_OF_FRAMES, "NumberOfFrames").map_err(|m| bad(file, m))?
        }
    };
    let e = obj
        .take(PIXEL_DATA)
        .ok_or_else(|| bad(file, "has no pixel data"))?;
    if let Some(codec) = part.codec {
        let dicom_core::value::Value::PixelSequence(seq) = e.into_value() else {
            return Err(bad(
                file,
                format!(
                    "its transfer syntax is {}, but its pixel data is not encapsulated",
                    codec.name
                ),
            ));
        };
        let (offsets, fragments) = seq.into_parts();
        let frames =
            encapsulated::frames(&offsets, fragments, frames as usize).map_err(|m| bad(file, m))?;
        return Ok(Pixels::Frames(codec, frames));
    }
    let value = e.value().primitive().ok_or_else(|| {
        bad(
            file,
            "its pixel data is encapsulated (compressed), which is not read",
        )
    })?;
    use dicom_core::PrimitiveValue as V;
    // The parser decodes OW data into native 16-bit words; the file's bytes are those words in
    // its byte order again.
    let bytes: Vec<u8> = match value {
        V::Empty => vec![],
        V::U8(b) => b.to_vec(),
        V::U16(w) if l.big_endian => w.iter().flat_map(|w| w.to_be_bytes()).collect(),
        V::U16(w) => w.iter().flat_map(|w| w.to_le_bytes()).collect(),
        _ => return Err(bad(file, "its pixel data is not of VR OB or OW")),
    };
    let want = l.frame_bytes() * frames as u64;
    // An odd length is padded to an even one.
    let got = bytes.len() as u64;
    if got != want && got != want + (want & 1) {
        return Err(bad(
            file,
            format!(
                "holds {got} bytes of pixel data, but {frames} frame{} of {} rows × {} columns of {} bits need {want}{}",
                if frames == 1 { "" } else { "s" },
                l.rows,
                l.columns,
                l.bits,
                if got < want { " (truncated)" } else { "" }
            ),
        ));
    }
    Ok(Pixels::Native(bytes))
}

/// Decodes one frame's `bytes` into `out`: the low `stored` bits of each sample, sign-extended
/// where signed, rescaled as the slice says.
fn decode(bytes: &[u8], l: &Layout, s: &Slice, out: &mut Vec<f32>) {
    let size = l.bits as usize / 8;
    let shift = 64 - l.stored as u32;
    out.extend(bytes.chunks_exact(size).map(|c| {
        let v = c.iter().enumerate().fold(0u64, |v, (i, &b)| {
            let at = if l.big_endian { size - 1 - i } else { i };
            v | (b as u64) << (8 * at)
        });
        let v = if l.signed {
            ((v << shift) as i64 >> shift) as f64
        } else {
            ((v << shift) >> shift) as f64
        };
        (v * s.slope + s.intercept) as f32
    }));
}
