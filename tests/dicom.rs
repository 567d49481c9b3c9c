//! DICOM series: pydicom's clean CT series is the volume its own pixel arrays give, stacked by
//! position and rescaled (pydicom's reading, not isocast's, is the truth); pydicom's broken
//! series are refused; series written here (a sampled sphere in every orientation a scanner
//! writes, each transfer syntax read, per-slice rescaling, a multi-frame file) render what the
//! same samples render from an NRRD file, and an oblique one where the analytic sphere is;
//! every bit depth and sign reads as written; hostile series are refused with status 2 and one
//! line naming the file or directory.

mod support;

use std::path::{Path, PathBuf};

use dicom_core::value::{DataSetSequence, PixelFragmentSequence};
use dicom_core::{DataElement, PrimitiveValue, VR};
use dicom_object::{FileMetaTableBuilder, InMemDicomObject, Tag};
use glam::{DMat3, DVec3, UVec3};
use isocast::field::dicom::read_dicom;
use isocast::field::{Frame, Volume};
use support::ball::{CAMERA, CENTRE, DIMS, ORIGIN};

/// Exact in binary and in decimal, so that the steps the reader takes from the slices'
/// positions are these spacings exactly and the renders can agree bit for bit.
const SPACING: [f64; 3] = [1.0, 1.25, 0.75];
use support::{depth_bits, isocast, one_field_scene, scene_is_refused, tmp};

const EXPLICIT_LE: &str = "1.2.840.10008.1.2.1";
const IMPLICIT_LE: &str = "1.2.840.10008.1.2";
const EXPLICIT_BE: &str = "1.2.840.10008.1.2.2";
const RLE: &str = "1.2.840.10008.1.2.5";
const JPEG_BASELINE: &str = "1.2.840.10008.1.2.4.50";
const JPEG_LOSSLESS: &str = "1.2.840.10008.1.2.4.70";
const CT_IMAGE: &str = "1.2.840.10008.5.1.4.1.1.2";
const ENHANCED_CT: &str = "1.2.840.10008.5.1.4.1.1.2.1";

/// One image as a test writes it; `tweak` changes or adds elements last (hostile cases).
#[derive(Clone)]
struct Image {
    syntax: &'static str,
    series: String,
    rows: u16,
    columns: u16,
    position: DVec3,
    /// Row direction, then column direction.
    orientation: [DVec3; 2],
    /// Between rows, then between columns.
    spacing: [f64; 2],
    slope: f64,
    intercept: f64,
    pixels: Vec<i16>,
    extra: Vec<DataElement<InMemDicomObject>>,
}

fn ds(v: &[f64]) -> PrimitiveValue {
    let s: Vec<String> = v.iter().map(|x| format!("{x}")).collect();
    PrimitiveValue::from(s.join("\\"))
}

fn el(g: u16, e: u16, vr: VR, v: PrimitiveValue) -> DataElement<InMemDicomObject> {
    DataElement::new(Tag(g, e), vr, v)
}

impl Image {
    fn elements(&self) -> Vec<DataElement<InMemDicomObject>> {
        let [r, c] = self.orientation;
        let us = |v: u16| PrimitiveValue::from(v);
        vec![
            el(0x0008, 0x0016, VR::UI, CT_IMAGE.into()),
            el(0x0008, 0x0060, VR::CS, "CT".into()),
            el(0x0020, 0x000E, VR::UI, self.series.as_str().into()),
            el(0x0020, 0x0032, VR::DS, ds(&self.position.to_array())),
            el(0x0020, 0x0037, VR::DS, ds(&[r.x, r.y, r.z, c.x, c.y, c.z])),
            el(0x0028, 0x0002, VR::US, us(1)),
            el(0x0028, 0x0004, VR::CS, "MONOCHROME2".into()),
            el(0x0028, 0x0010, VR::US, us(self.rows)),
            el(0x0028, 0x0011, VR::US, us(self.columns)),
            el(0x0028, 0x0030, VR::DS, ds(&self.spacing)),
            el(0x0028, 0x0100, VR::US, us(16)),
            el(0x0028, 0x0101, VR::US, us(16)),
            el(0x0028, 0x0102, VR::US, us(15)),
            el(0x0028, 0x0103, VR::US, us(1)),
            el(0x0028, 0x1052, VR::DS, ds(&[self.intercept])),
            el(0x0028, 0x1053, VR::DS, ds(&[self.slope])),
        ]
    }

    fn write(&self, path: &Path) {
        let mut obj = InMemDicomObject::from_element_iter(self.elements());
        let words: Vec<u16> = self.pixels.iter().map(|&v| v as u16).collect();
        if self.syntax == RLE {
            obj.put(encapsulated(vec![rle(&words)]));
        } else {
            obj.put(el(
                0x7FE0,
                0x0010,
                VR::OW,
                PrimitiveValue::U16(words.into()),
            ));
        }
        for e in &self.extra {
            obj.put(e.clone());
        }
        save(obj, CT_IMAGE, self.syntax, path);
    }
}

/// Encapsulated pixel data of `fragments`, with an empty basic offset table.
fn encapsulated(fragments: Vec<Vec<u8>>) -> DataElement<InMemDicomObject> {
    DataElement::new(
        Tag(0x7FE0, 0x0010),
        VR::OB,
        PixelFragmentSequence::new(vec![], fragments),
    )
}

/// One frame of 16-bit samples RLE-encoded (PS3.5 Annex G): a 64-byte header of segment
/// offsets, then the samples' high bytes and their low bytes, each PackBits-coded (runs of 3
/// or more equal bytes replicated, the rest literal).
fn rle(words: &[u16]) -> Vec<u8> {
    let planes = [
        words.iter().map(|w| (w >> 8) as u8).collect::<Vec<u8>>(),
        words.iter().map(|&w| w as u8).collect(),
    ];
    let mut out = vec![0u8; 64];
    out[..4].copy_from_slice(&2u32.to_le_bytes());
    for (i, plane) in planes.iter().enumerate() {
        let at = out.len() as u32;
        out[4 + 4 * i..8 + 4 * i].copy_from_slice(&at.to_le_bytes());
        out.extend(packbits(plane));
        if out.len() % 2 == 1 {
            out.push(0);
        }
    }
    out
}

fn packbits(b: &[u8]) -> Vec<u8> {
    let (mut out, mut i) = (vec![], 0);
    while i < b.len() {
        let run = b[i..].iter().take(128).take_while(|&&x| x == b[i]).count();
        if run >= 3 {
            out.extend([(1 - run as i32) as i8 as u8, b[i]]);
            i += run;
            continue;
        }
        // A literal run up to the next run of 3.
        let mut j = i;
        while j < b.len()
            && j - i < 128
            && !(j + 2 < b.len() && b[j] == b[j + 1] && b[j] == b[j + 2])
        {
            j += 1;
        }
        out.push((j - i - 1) as u8);
        out.extend(&b[i..j]);
        i = j;
    }
    out
}

fn save(obj: InMemDicomObject, class: &str, syntax: &str, path: &Path) {
    let meta = FileMetaTableBuilder::new()
        .media_storage_sop_class_uid(class)
        .media_storage_sop_instance_uid("1.2.3.4.5.6.7")
        .transfer_syntax(syntax);
    obj.with_meta(meta).unwrap().write_to_file(path).unwrap();
}

/// The sphere of `support::ball` quantised as a scanner stores it: `round(64 d)` in i16 with
/// slope 1/64, exact in binary. The samples each written layout must give back.
fn quantised(i: u32, j: u32, k: u32) -> i16 {
    let p = DVec3::from_array(ORIGIN)
        + DVec3::new(i as f64, j as f64, k as f64) * DVec3::from_array(SPACING);
    (((p - DVec3::from_array(CENTRE)).length() - 9.0) * 64.0).round() as i16
}

/// The quantised sphere in the primitive's frame, as isocast stores it.
fn quantised_volume() -> Volume {
    let mut data = vec![];
    for k in 0..DIMS[2] {
        for j in 0..DIMS[1] {
            for i in 0..DIMS[0] {
                data.push(quantised(i, j, k) as f32 / 64.0);
            }
        }
    }
    Volume {
        dims: UVec3::from_array(DIMS),
        frame: Frame::new(DVec3::from_array(ORIGIN), DVec3::from_array(SPACING)),
        data,
    }
}

/// How a series lays the sphere's grid out: its slice size (rows, columns), slice count, the
/// grid node of pixel (column a, row b) of slice c, and the world directions of a row, a column
/// and the slice step, as unit axes.
struct Layout {
    name: &'static str,
    size: [u32; 3],
    node: fn([u32; 3]) -> [u32; 3],
    axes: [usize; 3],
    signs: [f64; 3],
}

/// Writes the sphere as the series `l` says into `dir`, one file per slice (in an order unlike
/// the slices', with an intercept of its own each), in `syntax`.
fn write_series(dir: &Path, l: &Layout, syntax: &'static str) {
    std::fs::create_dir_all(dir).unwrap();
    let (o, s) = (DVec3::from_array(ORIGIN), DVec3::from_array(SPACING));
    let unit = |a: usize| {
        let mut v = DVec3::ZERO;
        v[l.axes[a]] = l.signs[a];
        v
    };
    let [cols, rows, n] = l.size;
    for c in 0..n {
        let at = |a, b| (l.node)([a, b, c]);
        let first = DVec3::from_array(at(0, 0).map(|v| v as f64));
        let shift = 100 * c as i16;
        let mut pixels = vec![];
        for b in 0..rows {
            for a in 0..cols {
                let [i, j, k] = at(a, b);
                pixels.push(quantised(i, j, k) - shift);
            }
        }
        let image = Image {
            syntax,
            series: "1.2.826.0.1.3680043.2.1125.1".into(),
            rows: rows as u16,
            columns: cols as u16,
            position: o + first * s,
            orientation: [unit(0), unit(1)],
            spacing: [s[l.axes[1]], s[l.axes[0]]],
            slope: 1.0 / 64.0,
            intercept: shift as f64 / 64.0,
            pixels,
            extra: vec![],
        };
        // Files named against the slice order: the reader orders by position.
        image.write(&dir.join(format!("IM{:04}", (n - 1 - c) * 7 % 1000)));
    }
    // Not DICOM, passed over.
    std::fs::write(dir.join("README"), "not a slice\n").unwrap();
}

/// Every orientation a scanner writes, in every transfer syntax read, with a README beside the
/// slices: the same depth map bit for bit as the same samples in an NRRD file; and the volume
/// read is those samples in that frame.
#[test]
fn every_series_layout_renders_what_its_samples_render() {
    let d = tmp("dicom-layouts");
    isocast::field::nrrd::write_nrrd(&d.join("want.nrrd"), &quantised_volume()).unwrap();
    let want = depth_bits(&d, &one_field_scene(&d, "file", "want.nrrd"), CAMERA);
    assert!(want.iter().any(|&b| f32::from_bits(b).is_finite()));
    let [nx, ny, nz] = DIMS;
    let layouts = [
        Layout {
            name: "axial",
            size: [nx, ny, nz],
            node: |n| n,
            axes: [0, 1, 2],
            signs: [1.0; 3],
        },
        // LPS-style: columns run along −x, rows along −y, slices downwards.
        Layout {
            name: "flipped",
            size: [nx, ny, nz],
            node: |[a, b, c]| [DIMS[0] - 1 - a, DIMS[1] - 1 - b, DIMS[2] - 1 - c],
            axes: [0, 1, 2],
            signs: [-1.0; 3],
        },
        // Sagittal: columns along y, rows along −z, slices along x.
        Layout {
            name: "sagittal",
            size: [ny, nz, nx],
            node: |[a, b, c]| [c, a, DIMS[2] - 1 - b],
            axes: [1, 2, 0],
            signs: [1.0, -1.0, 1.0],
        },
    ];
    for l in &layouts {
        for syntax in [EXPLICIT_LE, IMPLICIT_LE, EXPLICIT_BE, RLE] {
            let name = format!("{}-{syntax}", l.name);
            write_series(&d.join(&name), l, syntax);
            let vol = read_dicom(&d.join(&name), None, 1 << 30).unwrap();
            let q = quantised_volume();
            assert_eq!(
                (vol.dims, vol.frame.spacing),
                (q.dims, q.frame.spacing),
                "{name}"
            );
            assert!(
                (vol.frame.origin - q.frame.origin).abs().max_element() < 1e-9,
                "{name}"
            );
            assert_eq!(
                vol.data, q.data,
                "{name}: the samples, rescaled slice by slice"
            );
            let scene = one_field_scene(&d, "file", &name);
            assert_eq!(depth_bits(&d, &scene, CAMERA), want, "{name}");
        }
    }
}

/// The sphere's axial layout as one enhanced multi-frame file: each frame's position in its
/// per-frame functional group, the orientation, pixel spacing and rescaling shared.
#[test]
fn a_multi_frame_file_is_its_frames_stacked() {
    let d = tmp("dicom-multiframe");
    let [nx, ny, nz] = DIMS;
    let (o, s) = (DVec3::from_array(ORIGIN), DVec3::from_array(SPACING));
    let item = |e: Vec<DataElement<InMemDicomObject>>| InMemDicomObject::from_element_iter(e);
    let seq = |g, e, items: Vec<InMemDicomObject>| {
        DataElement::new(Tag(g, e), VR::SQ, DataSetSequence::from(items))
    };
    let mut per_frame = vec![];
    let mut words = vec![];
    // Frames stored top down: the reader orders them by position.
    for k in (0..nz).rev() {
        let p = o + DVec3::new(0.0, 0.0, k as f64 * s.z);
        let position = el(0x0020, 0x0032, VR::DS, ds(&p.to_array()));
        per_frame.push(item(vec![seq(0x0020, 0x9113, vec![item(vec![position])])]));
        for j in 0..ny {
            for i in 0..nx {
                words.push(quantised(i, j, k) as u16);
            }
        }
    }
    let shared = item(vec![
        seq(
            0x0020,
            0x9116,
            vec![item(vec![el(
                0x0020,
                0x0037,
                VR::DS,
                ds(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
            )])],
        ),
        seq(
            0x0028,
            0x9110,
            vec![item(vec![el(0x0028, 0x0030, VR::DS, ds(&[s.y, s.x]))])],
        ),
        seq(
            0x0028,
            0x9145,
            vec![item(vec![
                el(0x0028, 0x1052, VR::DS, ds(&[0.0])),
                el(0x0028, 0x1053, VR::DS, ds(&[1.0 / 64.0])),
            ])],
        ),
    ]);
    let base = Image {
        syntax: EXPLICIT_LE,
        series: "1.2.3".into(),
        rows: ny as u16,
        columns: nx as u16,
        position: DVec3::ZERO,
        orientation: [DVec3::X, DVec3::Y],
        spacing: [1.0, 1.0],
        slope: 1.0,
        intercept: 0.0,
        pixels: vec![],
        extra: vec![],
    };
    // The top-level plane and rescaling of a single-frame image are left out: the groups hold them.
    let skip = [
        Tag(0x0020, 0x0032),
        Tag(0x0020, 0x0037),
        Tag(0x0028, 0x0030),
        Tag(0x0028, 0x1052),
        Tag(0x0028, 0x1053),
    ];
    let mut obj = InMemDicomObject::from_element_iter(
        base.elements()
            .into_iter()
            .filter(|e| !skip.contains(&e.header().tag)),
    );
    obj.put(el(
        0x0028,
        0x0008,
        VR::IS,
        PrimitiveValue::from(nz.to_string()),
    ));
    obj.put(seq(0x5200, 0x9229, vec![shared]));
    obj.put(seq(0x5200, 0x9230, per_frame));
    // Uncompressed, and RLE-compressed one fragment a frame.
    let frame = (nx * ny) as usize;
    let fragments = words.chunks(frame).map(rle).collect();
    for (syntax, pixels) in [
        (
            EXPLICIT_LE,
            el(0x7FE0, 0x0010, VR::OW, PrimitiveValue::U16(words.into())),
        ),
        (RLE, encapsulated(fragments)),
    ] {
        let mut obj = obj.clone();
        obj.put(pixels);
        let file = d.join(format!("ct-{syntax}.dcm"));
        save(obj, ENHANCED_CT, syntax, &file);
        let vol = read_dicom(&file, None, 1 << 30).unwrap();
        let q = quantised_volume();
        assert_eq!((vol.dims, vol.frame.spacing), (q.dims, q.frame.spacing));
        assert!((vol.frame.origin - q.frame.origin).abs().max_element() < 1e-9);
        assert_eq!(vol.data, q.data, "{syntax}");
    }
}

/// A JPEG baseline series (8-bit samples, coded by an encoder of its own project): read within
/// the codec's error of the samples coded, with one warning that they are lossy.
#[test]
fn a_jpeg_baseline_series_reads_near_its_samples_with_a_warning() {
    let d = tmp("dicom-jpeg");
    let (n, slices) = (16u32, 3usize);
    let sample = |i: u32, j: u32, k: usize| (40 + 8 * i + 4 * j + 10 * k as u32) as u8;
    let us = |g, e, v: u16| el(g, e, VR::US, PrimitiveValue::from(v));
    std::fs::create_dir_all(d.join("jpeg")).unwrap();
    for k in 0..slices {
        let pixels: Vec<u8> = (0..n * n).map(|p| sample(p % n, p / n, k)).collect();
        let mut jpeg = Vec::new();
        jpeg_encoder::Encoder::new(&mut jpeg, 100)
            .encode(&pixels, n as u16, n as u16, jpeg_encoder::ColorType::Luma)
            .unwrap();
        let mut image = small(k);
        (image.syntax, image.rows, image.columns) = (JPEG_BASELINE, n as u16, n as u16);
        (image.slope, image.intercept) = (1.0, 0.0);
        image.extra = vec![
            us(0x0028, 0x0100, 8),
            us(0x0028, 0x0101, 8),
            us(0x0028, 0x0102, 7),
            us(0x0028, 0x0103, 0),
            encapsulated(vec![jpeg]),
        ];
        image.write(&d.join(format!("jpeg/{k}.dcm")));
    }
    let vol = read_dicom(&d.join("jpeg"), None, 1 << 20).unwrap();
    assert_eq!(vol.dims, UVec3::new(n, n, slices as u32));
    let mut worst = 0.0f32;
    for k in 0..slices {
        for j in 0..n {
            for i in 0..n {
                let at = (k as u32 * n * n + j * n + i) as usize;
                worst = worst.max((vol.data[at] - sample(i, j, k) as f32).abs());
            }
        }
    }
    assert!(worst <= 4.0, "decoded within the codec's error: {worst}");
    std::fs::write(
        d.join("j.toml"),
        "[fields]\nv = { file = \"jpeg\", iso = 100 }\n",
    )
    .unwrap();
    let o = isocast(&["render", "j.toml", "--width", "8", "--height", "8"], &d);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one warning: {err}");
    assert!(
        err.contains("warning") && err.contains("JPEG baseline") && err.contains("jpeg"),
        "{err}"
    );
}

/// Three 8 × 8 slices coded by libjpeg-turbo as lossless JPEG, predictor 1 (process 14 SV1),
/// 16-bit: sample (i, j) of slice k is (997 i + 6007 j + 22381 k) mod 65536.
const LOSSLESS_16: [&str; 3] = [
    concat!(
        "ffd8ffe000104a46494600010100000100010000ffc3000b100008000801011100ffc4001600010101000000",
        "000000000000000000000a0d10ffda0008010100010000cf95f2be57caf95f2be5aeeef95f2be57caf95f2be",
        "5aeeef95f2be57caf95f2be5aeeef95f2be57caf95f2be5aeeef95f2be57caf95f2be5aeeef95f2be57caf95",
        "f2be5aeeef95f2be57caf95f2be5aeeef95f2be57caf95f2be5fffd9",
    ),
    concat!(
        "ffd8ffe000104a46494600010100000100010000ffc3000b100008000801011100ffc4001600010101000000",
        "000000000000000000000a0d0effda0008010100010000cbb63e57caf95f2be57caf96bbbbe57caf95f2be57",
        "caf96bbbbe57caf95f2be57caf96bbbbe57caf95f2be57caf96bbbbe57caf95f2be57caf96bbbbe57caf95f2",
        "be57caf96bbbbe57caf95f2be57caf96bbbbe57caf95f2be57caf97fffd9",
    ),
    concat!(
        "ffd8ffe000104a46494600010100000100010000ffc3000b100008000801011100ffc4001600010101000000",
        "000000000000000000000a0d0effda0008010100010000d76d3e57caf95f2be57caf96bbbbe57caf95f2be57",
        "caf96bbbbe57caf95f2be57caf96bbbbe57caf95f2be57caf96bbbbe57caf95f2be57caf96bbbbe57caf95f2",
        "be57caf96bbbbe57caf95f2be57caf96bbbbe57caf95f2be57caf97fffd9",
    ),
];

/// The same as lossless JPEG, predictor 7 (process 14), 12-bit: the low 12 bits of the signed
/// sample (37 i + 101 j + 211 k) mod 4096 − 2048.
const LOSSLESS_12: [&str; 3] = [
    concat!(
        "ffd8ffe000104a46494600010100000100010000ffc3000b0c0008000801011100ffc4001600010101000000",
        "00000000000000000000070600ffda0008010100070000d4b4b4b4b4b4b4aca8a8a8a8a8a8a8aca8a8a8a8a8",
        "a8a8aca8a8a8a8a8a8a8aca8a8a8a8a8a8a8aca8a8a8a8a8a8a8aca8a8a8a8a8a8a8aca8a8a8a8a8a8a8bfff",
        "d9",
    ),
    concat!(
        "ffd8ffe000104a46494600010100000100010000ffc3000b0c0008000801011100ffc4001600010101000000",
        "00000000000000000000070608ffda0008010100070000da74b4b4b4b4b4b4aca8a8a8a8a8a8a8aca8a8a8a8",
        "a8a8a8aca8a8a8a8a8a8a8aca8a8a8a8a8a8a8aca8a8a8a8a8a8a8aca8a8a8a8a8a8a8aca8a8a8a8a8a8a8bf",
        "ffd9",
    ),
    concat!(
        "ffd8ffe000104a46494600010100000100010000ffc3000b0c0008000801011100ffc4001600010101000000",
        "00000000000000000000070609ffda0008010100070000da6a5a5a5a5a5a5a56545454545454545654545454",
        "545454565454545454545456545454545454545654545454545454565454545454545456545454545454545f",
        "ffd9",
    ),
];

/// Lossless JPEG slices coded by another project's encoder (libjpeg-turbo), 16-bit unsigned
/// and 12-bit signed in 16 bits allocated: read as the samples coded, exactly.
#[test]
fn lossless_jpeg_series_read_as_the_samples_coded() {
    let d = tmp("dicom-lossless-jpeg");
    let unhex = |h: &str| -> Vec<u8> {
        (0..h.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&h[i..i + 2], 16).unwrap())
            .collect()
    };
    let us = |g, e, v: u16| el(g, e, VR::US, PrimitiveValue::from(v));
    /// Name, syntax, the frames, bits stored, signed, and sample (i, j, k).
    type Case = (
        &'static str,
        &'static str,
        [&'static str; 3],
        u16,
        u16,
        fn(i32, i32, i32) -> f32,
    );
    let cases: [Case; 2] = [
        ("sv1-16", JPEG_LOSSLESS, LOSSLESS_16, 16, 0, |i, j, k| {
            ((997 * i + 6007 * j + 22381 * k) % 65536) as f32
        }),
        (
            "p14-12",
            "1.2.840.10008.1.2.4.57",
            LOSSLESS_12,
            12,
            1,
            |i, j, k| ((37 * i + 101 * j + 211 * k) % 4096 - 2048) as f32,
        ),
    ];
    for (name, syntax, frames, stored, signed, value) in cases {
        let dir = d.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        for (k, frame) in frames.iter().enumerate() {
            let mut image = small(k);
            (image.syntax, image.rows, image.columns) = (syntax, 8, 8);
            (image.slope, image.intercept) = (1.0, 0.0);
            image.extra = vec![
                us(0x0028, 0x0101, stored),
                us(0x0028, 0x0102, stored - 1),
                us(0x0028, 0x0103, signed),
                encapsulated(vec![unhex(frame)]),
            ];
            image.write(&dir.join(format!("{k}.dcm")));
        }
        let vol = read_dicom(&dir, None, 1 << 20).unwrap();
        assert_eq!(vol.dims, UVec3::new(8, 8, 3), "{name}");
        let want: Vec<f32> = (0..3)
            .flat_map(|k| (0..8).flat_map(move |j| (0..8).map(move |i| value(i, j, k))))
            .collect();
        assert_eq!(vol.data, want, "{name}");
    }
}

/// An oblique series, the slices turned 30° about (1, 1, 1): the sphere it samples renders
/// where the primitive's grid has it, within the bounds an axis-aligned grid half a voxel off
/// the primitive's meets (as the NIfTI test has them).
#[test]
fn an_oblique_series_renders_where_the_sphere_is() {
    let d = tmp("dicom-oblique");
    let prim = "[grid]\ndims = [32, 32, 32]\norigin = [1, -7, -5]\n[fields]\nball = { sphere = { center = [17, 9, 11], radius = 9 } }\n";
    std::fs::write(d.join("prim.toml"), prim).unwrap();
    let want = depth_bits(&d, "prim.toml", CAMERA);
    let rot = DMat3::from_axis_angle(DVec3::ONE.normalize(), 30f64.to_radians());
    let c = DVec3::from_array(CENTRE);
    let n = 30u32;
    // Off the sphere's centre, so that a wrong rotation moves the sphere.
    let write = |dir: &str, r: DMat3| {
        let o = c + DVec3::new(3.0, -2.0, 1.0) - r * DVec3::splat((n - 1) as f64 / 2.0);
        std::fs::create_dir_all(d.join(dir)).unwrap();
        for k in 0..n {
            let mut pixels = vec![];
            for j in 0..n {
                for i in 0..n {
                    let p = o + r * DVec3::new(i as f64, j as f64, k as f64);
                    pixels.push((((p - c).length() - 9.0) * 64.0).round() as i16);
                }
            }
            let image = Image {
                syntax: EXPLICIT_LE,
                series: "1.2.3".into(),
                rows: n as u16,
                columns: n as u16,
                position: o + r.z_axis * k as f64,
                orientation: [r.x_axis, r.y_axis],
                spacing: [1.0, 1.0],
                slope: 1.0 / 64.0,
                intercept: 0.0,
                pixels,
                extra: vec![],
            };
            image.write(&d.join(dir).join(format!("{k}.dcm")));
        }
    };
    write("oblique", rot);
    write("shifted", DMat3::IDENTITY);
    let vol = read_dicom(&d.join("oblique"), None, 1 << 30).unwrap();
    assert!(
        !vol.frame.is_axis_aligned(),
        "an oblique series keeps its matrix"
    );
    support::renders_near(&d, &["oblique"], "shifted", &want, CAMERA);
}

/// The folder of pydicom's test series (`ISOCAST_PYDICOM`: where its wheel is unpacked, as
/// .ci/run does it), or `None` (the calling test skips, saying why).
fn pydicom_series() -> Option<PathBuf> {
    let Ok(root) = std::env::var("ISOCAST_PYDICOM") else {
        eprintln!("skipped: ISOCAST_PYDICOM is not set (.ci/run unpacks pydicom's wheel there)");
        return None;
    };
    let d = Path::new(&root).join("pydicom/data/test_files/dicomdirtests");
    if !d.is_dir() {
        eprintln!("skipped: {} is not there", d.display());
        return None;
    }
    Some(d)
}

/// The folder of pydicom's single test files, or `None` (skipped, as [`pydicom_series`]).
fn pydicom_files() -> Option<PathBuf> {
    Some(pydicom_series()?.parent()?.to_path_buf())
}

/// The image of `file` as a series of 3 slices 2 mm apart along its normal in `dir`, each with
/// an instance UID of its own; a plane (axial at the origin, 1 mm pixels) where it has none.
/// The pixel data is written back as it is, encapsulated or not.
fn restack(file: &Path, dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    for k in 0..3 {
        let mut obj = dicom_object::open_file(file).unwrap();
        let get = |obj: &dicom_object::DefaultDicomObject, g, e, default: &[f64]| {
            // As text: some of pydicom's files hold these as bytes (VR UN).
            let text = obj.element(Tag(g, e)).ok().and_then(|e| match e.vr() {
                VR::UN => String::from_utf8(e.to_bytes().ok()?.to_vec()).ok(),
                _ => Some(e.to_str().ok()?.into_owned()),
            });
            text.and_then(|t| {
                t.trim_matches(|c: char| c.is_whitespace() || c == '\0')
                    .split('\\')
                    .map(|x| x.trim().parse().ok())
                    .collect::<Option<Vec<f64>>>()
            })
            .unwrap_or(default.to_vec())
        };
        let o = get(&obj, 0x0020, 0x0037, &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let p = DVec3::from_slice(&get(&obj, 0x0020, 0x0032, &[0.0; 3]));
        let spacing = get(&obj, 0x0028, 0x0030, &[1.0, 1.0]);
        let normal = DVec3::from_slice(&o[..3]).cross(DVec3::from_slice(&o[3..]));
        let q = p + normal * 2.0 * k as f64;
        obj.put(el(0x0020, 0x0037, VR::DS, ds(&o)));
        obj.put(el(0x0020, 0x0032, VR::DS, ds(&q.to_array())));
        obj.put(el(0x0028, 0x0030, VR::DS, ds(&spacing)));
        let uid = format!("1.2.826.0.1.3680043.2.1125.9.{k}");
        obj.put(el(0x0008, 0x0018, VR::UI, uid.as_str().into()));
        obj.write_to_file(dir.join(format!("{k}.dcm"))).unwrap();
    }
}

/// pydicom's compressed files with uncompressed twins (the same image, as pydicom's own
/// tests hold them): each restacked into a series reads as its twin does, bit for bit.
#[test]
fn pydicoms_compressed_files_read_as_their_uncompressed_twins() {
    let Some(d) = pydicom_files() else {
        return;
    };
    let s = tmp("dicom-pydicom-twins");
    restack(&d.join("MR_small.dcm"), &s.join("twin"));
    let want = read_dicom(&s.join("twin"), None, 1 << 30).unwrap();
    assert_eq!(want.dims, UVec3::new(64, 64, 3));
    for file in ["MR_small_RLE.dcm", "MR_small_jp2klossless.dcm"] {
        restack(&d.join(file), &s.join(file));
        let vol = read_dicom(&s.join(file), None, 1 << 30).unwrap();
        assert_eq!(
            (vol.dims, vol.frame.spacing),
            (want.dims, want.frame.spacing),
            "{file}"
        );
        assert_eq!(vol.frame.origin, want.frame.origin, "{file}");
        let bits = |v: &Volume| v.data.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&vol), bits(&want), "{file}: the twin's samples");
    }
}

/// pydicom's lossy files: read, with one warning on stderr that says the samples are lossy;
/// pydicom's files that are not read: refused with status 2 and one line naming the file and
/// why (a syntax by its name, with the syntaxes read).
#[test]
fn pydicoms_lossy_files_warn_and_others_are_refused() {
    let Some(d) = pydicom_files() else {
        return;
    };
    let s = tmp("dicom-pydicom-compressed");
    let run = |name: &str, path: &Path| {
        let text = format!("[fields]\nv = {{ file = \"{}\" }}\n", path.display());
        std::fs::write(s.join(format!("{name}.toml")), text).unwrap();
        let o = isocast(
            &[
                "render",
                &format!("{name}.toml"),
                "--width",
                "8",
                "--height",
                "8",
            ],
            &s,
        );
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    for (file, word) in [
        ("JPEG2000.dcm", "JPEG 2000"),
        // The reversible wavelet, its layers cut: lossy as the file says.
        ("693_J2KI.dcm", "LossyImageCompression 01"),
    ] {
        restack(&d.join(file), &s.join(file));
        let (code, err) = run(file, &s.join(file));
        assert_eq!(code, Some(0), "{file}: {err}");
        let warning: Vec<_> = err.lines().filter(|l| l.contains("warning")).collect();
        assert_eq!(warning.len(), 1, "{file}: {err}");
        assert!(
            warning[0].contains("lossily") && warning[0].contains(word),
            "{file}: {err}"
        );
    }
    for (file, restacked, words) in [
        (
            "MR_small_jpeg_ls_lossless.dcm",
            true,
            &["JPEG-LS lossless", "which is not read", "RLE lossless"][..],
        ),
        (
            "image_dfl.dcm",
            false,
            &["deflated explicit VR little endian"],
        ),
        (
            "JPGExtended.dcm",
            true,
            &["12-bit samples coded by the DCT"],
        ),
        ("SC_rgb_rle.dcm", true, &["colour", "3 samples"]),
        ("SC_rgb_jpeg_gdcm.dcm", true, &["colour", "RGB"]),
        (
            "rtdose_rle_1frame.dcm",
            true,
            &["BitsAllocated is 32", "8 or 16"],
        ),
        // A dose grid's frames, placed by GridFrameOffsetVector, not by positions of their own.
        (
            "rtdose.dcm",
            false,
            &[
                "one plane",
                "no PlanePositionSequence per frame",
                "time series",
            ],
        ),
    ] {
        let path = if restacked {
            restack(&d.join(file), &s.join(file));
            s.join(file)
        } else {
            d.join(file)
        };
        let (code, err) = run(file, &path);
        assert_eq!(code, Some(2), "{file}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{file}: one line: {err}");
        assert!(err.contains(file), "{file}: names it: {err}");
        for w in words {
            assert!(err.contains(w), "{file}: expected '{w}' in: {err}");
        }
    }
}

/// pydicom's clean 5-slice CT series, read by pydicom itself (no numpy: the pixel bytes
/// unpacked by Python's struct), stacked along the slices' normal by position and rescaled:
/// isocast reads the same samples, in the same frame.
#[test]
fn pydicoms_clean_ct_series_is_the_volume_pydicom_reads() {
    let Some(d) = pydicom_series() else {
        return;
    };
    let series = d.join("98892001/CT5N");
    let script = r#"
import json, os, struct, sys
import pydicom
d = sys.argv[1]
ds = [pydicom.dcmread(os.path.join(d, f)) for f in sorted(os.listdir(d))]
r, c = [float(x) for x in ds[0].ImageOrientationPatient[:3]], [float(x) for x in ds[0].ImageOrientationPatient[3:]]
n = [r[1]*c[2]-r[2]*c[1], r[2]*c[0]-r[0]*c[2], r[0]*c[1]-r[1]*c[0]]
pos = lambda s: [float(x) for x in s.ImagePositionPatient]
ds.sort(key=lambda s: sum(a*b for a, b in zip(n, pos(s))))
values = []
for s in ds:
    fmt = '<%d%s' % (s.Rows * s.Columns, 'h' if s.PixelRepresentation else 'H')
    values += [v * float(s.RescaleSlope) + float(s.RescaleIntercept) for v in struct.unpack(fmt, s.PixelData)]
print(json.dumps({"dims": [ds[0].Columns, ds[0].Rows, len(ds)], "origin": pos(ds[0]),
    "orientation": r + c, "spacing": [float(x) for x in ds[0].PixelSpacing],
    "step": [b - a for a, b in zip(pos(ds[0]), pos(ds[1]))], "values": values}))
"#;
    let out = std::process::Command::new("python3")
        .args(["-c", script])
        .arg(&series)
        .env("PYTHONPATH", std::env::var("ISOCAST_PYDICOM").unwrap())
        .output();
    let out = match out {
        Ok(o) if o.status.success() => o,
        Ok(o) => {
            eprintln!(
                "skipped: pydicom does not run here: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            return;
        }
        Err(e) => {
            eprintln!("skipped: python3 does not run here: {e}");
            return;
        }
    };
    let truth: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let nums = |k: &str| -> Vec<f64> {
        truth[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let vol = read_dicom(&series, None, 1 << 30).unwrap();
    let dims = nums("dims");
    assert_eq!(vol.dims.to_array().map(f64::from).to_vec(), dims);
    // The series is axial (rows along +x, columns along +y): the frame is axis-aligned.
    assert_eq!(nums("orientation"), [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    assert!(vol.frame.is_axis_aligned());
    let (spacing, step) = (nums("spacing"), nums("step"));
    let want_spacing = DVec3::new(spacing[1], spacing[0], step[2]);
    assert!((vol.frame.spacing - want_spacing).abs().max_element() < 1e-9);
    assert_eq!(
        vol.frame.spacing.z, 2.5,
        "from the positions, as SliceThickness also says"
    );
    let origin = DVec3::from_slice(&nums("origin"));
    assert!((vol.frame.origin - origin).abs().max_element() < 1e-9);
    let values: Vec<f32> = nums("values").iter().map(|&v| v as f32).collect();
    assert_eq!(vol.data, values, "the samples in Hounsfield units");
    assert!(vol.data.iter().any(|&v| v < -500.0), "air, rescaled");
}

/// pydicom's series that are not one clean stack: each refused with status 2, the message
/// naming the directory (or file) and what is wrong; the mixed directory lists its series, and
/// picking one with `series` reaches that series' own fault.
#[test]
fn pydicoms_broken_series_are_refused() {
    let Some(d) = pydicom_series() else {
        return;
    };
    let s = tmp("dicom-pydicom-refused");
    let field = |dir: &str, extra: &str| {
        let p = d.join(dir).display().to_string();
        format!("[fields]\nv = {{ file = \"{p}\"{extra} }}\n")
    };
    let mr2 = "1.3.6.1.4.1.5962.1.1.0.0.0.1196533885.18148.0.136";
    let mr1 = "1.3.6.1.4.1.5962.1.1.0.0.0.1196533885.18148.0.134";
    for (dir, extra, words) in [
        (
            "77654033/CT2",
            "",
            &["CT2", "missing slices", "202.5 mm"][..],
        ),
        ("98892001/CT2N", "", &["CT2N", "not parallel"]),
        ("98892003/MR700", "", &["MR700", "not parallel"]),
        ("98892003/MR2", "", &["MR2", "3 series", mr2, "series = "]),
        (
            "98892003/MR2",
            &format!(", series = \"{mr2}\"")[..],
            &["MR2", "not parallel"],
        ),
        (
            "98892003/MR1",
            &format!(", series = \"{mr1}\"")[..],
            &["MR1", "one slice"],
        ),
        (
            "98892003/MR1",
            ", series = \"9.9\"",
            &["MR1", "no series '9.9'", mr1],
        ),
        ("77654033/CR1", "", &["6154", "ImagePositionPatient"]),
        (
            "98892001",
            "",
            &["98892001", "no DICOM images", "subdirectories"],
        ),
    ] {
        let o = {
            std::fs::write(s.join("s.toml"), field(dir, extra)).unwrap();
            isocast(&["render", "s.toml", "--width", "8", "--height", "8"], &s)
        };
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{dir}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{dir}: one line: {err}");
        for w in words {
            assert!(err.contains(w), "{dir}{extra}: expected '{w}' in: {err}");
        }
    }
}

/// The start of a JPEG stream up to its frame header `sof` (C0: baseline, C3: lossless) of
/// `bits`-bit samples, `x` × `y` pixels, one component; no scan follows.
fn jpeg_head(sof: u8, bits: u8, x: u16, y: u16) -> Vec<u8> {
    let mut b = vec![0xFF, 0xD8, 0xFF, 0xE0, 0, 4, 0, 0, 0xFF, sof, 0, 11, bits];
    b.extend(y.to_be_bytes());
    b.extend(x.to_be_bytes());
    b.extend([1, 1, 0x11, 0]);
    b
}

/// Compressed series with random bytes of their pixel data changed: each read is a volume or
/// an error, never a panic, and no codec is left to fail on a frame that passed the checks
/// (a caught codec panic says "its decoder failed").
#[test]
fn corrupted_compressed_frames_are_read_or_refused_never_panic() {
    let d = tmp("dicom-corrupt");
    let mut series = vec![];
    // The RLE sphere, and a JPEG lossless one where pydicom's files are there: their codecs.
    let l = Layout {
        name: "axial",
        size: DIMS,
        node: |n| n,
        axes: [0, 1, 2],
        signs: [1.0; 3],
    };
    write_series(&d.join("rle"), &l, RLE);
    series.push(d.join("rle"));
    if let Some(p) = pydicom_files() {
        restack(&p.join("MR_small_jp2klossless.dcm"), &d.join("j2k"));
        series.push(d.join("j2k"));
    }
    let mut rng = support::rng::Rng::new(22);
    for dir in &series {
        let files: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| {
                p.extension().is_some_and(|e| e == "dcm")
                    || p.file_name().unwrap().to_string_lossy().starts_with("IM")
            })
            .collect();
        let clean: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(f).unwrap()).collect();
        for _ in 0..150 {
            let k = rng.below(files.len());
            let mut bytes = clean[k].clone();
            // Past the header: the pixel data is the file's last part.
            let from = bytes.len() / 3;
            for _ in 0..1 + rng.below(6) {
                let at = from + rng.below(bytes.len() - from);
                bytes[at] = rng.below(256) as u8;
            }
            std::fs::write(&files[k], &bytes).unwrap();
            if let Err(e) = read_dicom(dir, None, 1 << 30) {
                assert!(!e.to_string().contains("decoder failed"), "{e}");
            }
            std::fs::write(&files[k], &clean[k]).unwrap();
        }
    }
}

/// A clean 2 × 2 × 3 series to break: slice `k` at z = k.
fn small(k: usize) -> Image {
    Image {
        syntax: EXPLICIT_LE,
        series: "1.2.3".into(),
        rows: 2,
        columns: 2,
        position: DVec3::new(0.0, 0.0, k as f64),
        orientation: [DVec3::X, DVec3::Y],
        spacing: [1.0, 1.0],
        slope: 1.0,
        intercept: -1024.0,
        pixels: vec![0, 1, 2, 3],
        extra: vec![],
    }
}

#[test]
fn hostile_series_exit_2_naming_what_is_wrong() {
    let d = tmp("dicom-hostile");
    type Case = (&'static str, &'static str, fn(&mut Image, usize));
    let cases: Vec<Case> = vec![
        ("clean", "", |_, _| {}),
        ("sizes", "one size", |i, k| {
            if k == 1 {
                (i.rows, i.pixels) = (3, vec![0; 6]);
            }
        }),
        ("gap", "missing slices", |i, k| {
            i.position.z = [0.0, 1.0, 3.0][k]
        }),
        ("uneven", "unevenly spaced", |i, k| {
            i.position.z = [0.0, 1.0, 2.5][k]
        }),
        ("same-plane", "one plane", |i, k| {
            i.position.z = [0.0, 1.0, 1.0][k]
        }),
        ("off-line", "one line", |i, k| {
            i.position.x = [0.0, 0.5, 0.0][k]
        }),
        ("turned", "not parallel", |i, k| {
            if k == 2 {
                i.orientation = [DVec3::Y, DVec3::X];
            }
        }),
        ("spacing", "PixelSpacing", |i, k| {
            i.spacing = [1.0, [1.0, 1.0, 2.0][k]]
        }),
        ("series", "3 series", |i, k| {
            i.series = format!("1.2.{k}");
        }),
        ("colour", "colour", |i, _| {
            i.extra = vec![el(0x0028, 0x0002, VR::US, PrimitiveValue::from(3u16))]
        }),
        ("bits", "BitsAllocated", |i, _| {
            i.extra = vec![el(0x0028, 0x0100, VR::US, PrimitiveValue::from(12u16))]
        }),
        ("rle", "", |i, _| i.syntax = RLE),
        ("jpeg", "not encapsulated", |i, _| i.syntax = JPEG_BASELINE),
        ("jpeg-ls", "JPEG-LS lossless", |i, _| {
            i.syntax = "1.2.840.10008.1.2.4.80"
        }),
        (
            "fragment-cut",
            "shorter than its 64-byte header (truncated)",
            |i, _| {
                i.syntax = RLE;
                i.extra = vec![encapsulated(vec![vec![2, 0, 0, 0]])];
            },
        ),
        ("rle-size", "segment 1 decodes to 3 bytes", |i, _| {
            i.syntax = RLE;
            i.extra = vec![encapsulated(vec![rle(&[0, 1, 2])])];
        }),
        (
            "rle-bits",
            "1 segments, but one sample of 16 bits has 2",
            |i, _| {
                i.syntax = RLE;
                let mut one = rle(&[0, 1, 2, 3]);
                one[0] = 1;
                i.extra = vec![encapsulated(vec![one])];
            },
        ),
        (
            "jpeg-bits",
            "8-bit samples, decoded to 1 byte each, but BitsAllocated is 16",
            |i, _| {
                i.syntax = JPEG_BASELINE;
                i.extra = vec![encapsulated(vec![jpeg_head(0xC0, 8, 2, 2)])];
            },
        ),
        ("jpeg-size", "3 × 2 pixels", |i, _| {
            i.syntax = JPEG_LOSSLESS;
            i.extra = vec![encapsulated(vec![jpeg_head(0xC3, 16, 3, 2)])];
        }),
        ("jpeg-cut", "does not decode", |i, _| {
            i.syntax = JPEG_LOSSLESS;
            i.extra = vec![encapsulated(vec![jpeg_head(0xC3, 16, 2, 2)])];
        }),
        ("j2k-size", "JPEG 2000 data is 5 × 5 pixels", |i, _| {
            i.syntax = "1.2.840.10008.1.2.4.90";
            let mut siz = vec![0xFF, 0x4F, 0xFF, 0x51, 0, 41, 0, 0];
            for v in [5u32, 5, 0, 0, 5, 5, 0, 0] {
                siz.extend(v.to_be_bytes());
            }
            siz.extend([0, 1, 15, 1, 1]);
            i.extra = vec![encapsulated(vec![siz])];
        }),
        ("short", "truncated", |i, _| i.pixels.truncate(2)),
        ("long", "bytes of pixel data", |i, _| {
            i.pixels.extend([0, 0])
        }),
        ("memory", "memory", |i, _| {
            (i.rows, i.columns) = (60000, 60000)
        }),
        ("nan", "ImagePositionPatient", |i, _| {
            i.extra = vec![el(0x0020, 0x0032, VR::DS, "0\\0\\NaN".into())]
        }),
        ("slant", "right angles", |i, _| {
            i.orientation = [DVec3::X, DVec3::new(0.5, 1.0, 0.0)]
        }),
        ("frames", "NumberOfFrames", |i, _| {
            i.extra = vec![el(0x0028, 0x0008, VR::IS, "999999".into())]
        }),
    ];
    for (name, word, change) in cases {
        let dir = d.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        for k in 0..3 {
            let mut image = small(k);
            change(&mut image, k);
            image.write(&dir.join(format!("{k}.dcm")));
        }
        if word.is_empty() {
            let vol = read_dicom(&dir, None, 1 << 20).unwrap();
            assert_eq!(vol.dims, UVec3::new(2, 2, 3));
            assert_eq!(&vol.data[..4], &[-1024.0, -1023.0, -1022.0, -1021.0]);
            continue;
        }
        let text = format!("[fields]\nv = {{ file = \"{name}\" }}\n");
        scene_is_refused(&d, "render", &format!("{name}.toml"), &text, word);
        let err = read_dicom(&dir, None, 1 << 20).unwrap_err().to_string();
        assert!(
            err.contains(name),
            "{name}: names the directory or a file in it: {err}"
        );
    }
    // A tilted gantry's stack, each slice shifted along its rows by the same step: read, with
    // a sheared frame whose third axis is that step.
    let tilted = d.join("tilted");
    std::fs::create_dir_all(&tilted).unwrap();
    for k in 0..3 {
        let mut image = small(k);
        image.position.x = 0.5 * k as f64;
        image.write(&tilted.join(format!("{k}.dcm")));
    }
    let vol = read_dicom(&tilted, None, 1 << 20).unwrap();
    assert!(!vol.frame.is_axis_aligned());
    let far = vol.frame.point_to_world(DVec3::new(0.0, 0.0, 2.0));
    assert!((far - DVec3::new(1.0, 0.0, 2.0)).length() < 1e-12, "{far}");
    // A series of one slice; a file that says it is DICOM but is not, among good slices; a
    // directory of no DICOM.
    std::fs::create_dir_all(d.join("one")).unwrap();
    small(0).write(&d.join("one/0.dcm"));
    let text = "[fields]\nv = { file = \"one\" }\n";
    scene_is_refused(&d, "render", "one.toml", text, "one slice");
    let broken = d.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    for k in 0..3 {
        small(k).write(&broken.join(format!("{k}.dcm")));
    }
    let mut junk = vec![0u8; 128];
    junk.extend(b"DICM\x02\x00\x01\x00garbage");
    std::fs::write(broken.join("9.dcm"), junk).unwrap();
    let text = "[fields]\nv = { file = \"broken\" }\n";
    scene_is_refused(&d, "render", "broken.toml", text, "9.dcm");
    // An element after the pixel data that says it holds nearly 4 GiB: refused on its length,
    // before the parser would reserve that much.
    let mut huge = std::fs::read(broken.join("0.dcm")).unwrap();
    huge.extend([
        0xE1, 0x7F, 0x10, 0x00, b'O', b'B', 0, 0, 0xF0, 0xFF, 0xFF, 0xFF,
    ]);
    std::fs::remove_file(broken.join("9.dcm")).unwrap();
    std::fs::write(broken.join("9.dcm"), huge).unwrap();
    let start = std::time::Instant::now();
    scene_is_refused(
        &d,
        "render",
        "broken.toml",
        text,
        "says it holds 4294967280 bytes",
    );
    assert!(
        start.elapsed().as_secs() < 2,
        "refused without reserving it"
    );
    // A fragment that says it holds 2 GiB, in a file of a few hundred bytes: refused on its
    // length by the walk over the encapsulated pixel data's items.
    let long = d.join("fragment-long");
    std::fs::create_dir_all(&long).unwrap();
    for k in 0..3 {
        let mut image = small(k);
        image.syntax = RLE;
        image.write(&long.join(format!("{k}.dcm")));
    }
    let mut bytes = std::fs::read(long.join("1.dcm")).unwrap();
    // The pixel data's header, the empty offset table's, then the fragment's item header.
    let at = bytes
        .windows(12)
        .position(|w| {
            w == [
                0xE0, 0x7F, 0x10, 0x00, b'O', b'B', 0, 0, 0xFF, 0xFF, 0xFF, 0xFF,
            ]
        })
        .unwrap();
    assert_eq!(
        &bytes[at + 12..at + 24],
        &[0xFE, 0xFF, 0x00, 0xE0, 0, 0, 0, 0, 0xFE, 0xFF, 0x00, 0xE0]
    );
    bytes[at + 24..at + 28].copy_from_slice(&0x8000_0000u32.to_le_bytes());
    std::fs::write(long.join("1.dcm"), bytes).unwrap();
    let text = "[fields]\nv = { file = \"fragment-long\" }\n";
    scene_is_refused(&d, "render", "fragment-long.toml", text, "fragment at byte");
    let err = read_dicom(&long, None, 1 << 20).unwrap_err().to_string();
    assert!(
        err.contains("1.dcm") && err.contains("2147483648 bytes"),
        "{err}"
    );
    std::fs::create_dir_all(d.join("none")).unwrap();
    std::fs::write(d.join("none/notes.txt"), "hello").unwrap();
    let text = "[fields]\nv = { file = \"none\" }\n";
    scene_is_refused(&d, "render", "none.toml", text, "no DICOM images");
    // The series key: only on a DICOM field.
    let text = "[fields]\nv = { sphere = { center = [0, 0, 0], radius = 1 }, series = \"1\" }\n[grid]\ndims = [4, 4, 4]\n";
    scene_is_refused(&d, "render", "prim.toml", text, "fields.v.series");
    std::fs::write(d.join("v.nrrd"), "").unwrap();
    let text = "[fields]\nv = { file = \"v.nrrd\", series = \"1\" }\n";
    scene_is_refused(&d, "render", "nrrd.toml", text, "only DICOM series");
}

/// Each depth and sign read, in either byte order: the low `BitsStored` bits, sign-extended
/// where `PixelRepresentation` is 1 (the bits above may hold overlays).
#[test]
fn bit_depths_signs_and_stored_bits_read_as_written() {
    let d = tmp("dicom-bits");
    let us = |g, e, v: u16| el(g, e, VR::US, PrimitiveValue::from(v));
    /// Name, bits allocated, stored, signed, the pixel bytes little-endian, the values.
    type Case = (&'static str, u16, u16, u16, Vec<u8>, [f32; 4]);
    let cases: [Case; 5] = [
        (
            "u8",
            8,
            8,
            0,
            vec![0, 1, 200, 255],
            [0.0, 1.0, 200.0, 255.0],
        ),
        (
            "i8",
            8,
            8,
            1,
            vec![0x80, 0xFF, 1, 0x7F],
            [-128.0, -1.0, 1.0, 127.0],
        ),
        (
            "i16-12",
            16,
            12,
            1,
            [0xA123u16, 0x0FFF, 0xF800, 0x07FF]
                .iter()
                .flat_map(|w| w.to_le_bytes())
                .collect(),
            [291.0, -1.0, -2048.0, 2047.0],
        ),
        (
            "i32",
            32,
            32,
            1,
            [-70000i32, 70000, -1, 1 << 24]
                .iter()
                .flat_map(|w| w.to_le_bytes())
                .collect(),
            [-70000.0, 70000.0, -1.0, 16777216.0],
        ),
        (
            "u32",
            32,
            32,
            0,
            [0u32, 1, 65536, 1 << 24]
                .iter()
                .flat_map(|w| w.to_le_bytes())
                .collect(),
            [0.0, 1.0, 65536.0, 16777216.0],
        ),
    ];
    for (name, bits, stored, signed, bytes, want) in cases {
        for syntax in [EXPLICIT_LE, EXPLICIT_BE] {
            let dir = d.join(format!("{name}-{}", syntax.rsplit('.').next().unwrap()));
            std::fs::create_dir_all(&dir).unwrap();
            // OB data is written as it is: the samples in the syntax's byte order.
            let size = bits as usize / 8;
            let ordered: Vec<u8> = bytes
                .chunks(size)
                .flat_map(|c| {
                    let mut c = c.to_vec();
                    if syntax == EXPLICIT_BE {
                        c.reverse();
                    }
                    c
                })
                .collect();
            for k in 0..2 {
                let mut image = small(k);
                (image.syntax, image.intercept) = (syntax, 0.0);
                image.extra = vec![
                    us(0x0028, 0x0100, bits),
                    us(0x0028, 0x0101, stored),
                    us(0x0028, 0x0102, stored - 1),
                    us(0x0028, 0x0103, signed),
                    el(
                        0x7FE0,
                        0x0010,
                        VR::OB,
                        PrimitiveValue::from(ordered.clone()),
                    ),
                ];
                image.write(&dir.join(format!("{k}.dcm")));
            }
            let vol = read_dicom(&dir, None, 1 << 20).unwrap();
            assert_eq!(&vol.data[..4], &want, "{}", dir.display());
            assert_eq!(&vol.data[4..], &want, "{}", dir.display());
        }
    }
}

/// Not run by default: writes a 512 × 512 × 512 CT-like series (a sphere of soft tissue in
/// air, with scanner-like noise) twice into `ISOCAST_DICOM_TIMING`, uncompressed and RLE, for
/// timing the reader on them (`render DIR.toml --stats` prints `load_ms`).
#[test]
#[ignore]
fn write_the_timing_series() {
    let Ok(root) = std::env::var("ISOCAST_DICOM_TIMING") else {
        eprintln!("skipped: ISOCAST_DICOM_TIMING is not set");
        return;
    };
    let n = 512u32;
    let mut rng = support::rng::Rng::new(7);
    for syntax in [EXPLICIT_LE, RLE] {
        let dir = Path::new(&root).join(if syntax == RLE { "rle" } else { "raw" });
        std::fs::create_dir_all(&dir).unwrap();
        for k in 0..n {
            let mut pixels = Vec::with_capacity((n * n) as usize);
            for j in 0..n {
                for i in 0..n {
                    let d = DVec3::new(i as f64, j as f64, k as f64) - DVec3::splat(255.5);
                    let tissue = if d.length() < 200.0 { 1040.0 } else { 0.0 };
                    pixels.push((tissue + (rng.f64() - 0.5) * 40.0) as i16);
                }
            }
            let image = Image {
                syntax,
                series: "1.2.3".into(),
                rows: n as u16,
                columns: n as u16,
                position: DVec3::new(0.0, 0.0, k as f64),
                orientation: [DVec3::X, DVec3::Y],
                spacing: [1.0, 1.0],
                slope: 1.0,
                intercept: -1024.0,
                pixels,
                extra: vec![],
            };
            image.write(&dir.join(format!("{k:04}.dcm")));
        }
    }
}
