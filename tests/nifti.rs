//! NIfTI-1 and NIfTI-2 volumes: every frame a scanner writes (sform, qform, voxel sizes alone; flipped and
//! permuted axes), as a `.nii` file or a `.hdr`/`.img` pair, puts each node where the primitive
//! puts it, so the renders agree bit for bit;
//! scaling is applied; pynrrd's NIfTI ball is its NRRD ball in its own frame; hostile files are
//! refused with status 2 and one line.

mod support;

use std::io::Write;

use glam::{DVec3, UVec3};
use isocast::field::nifti::read_nifti;
use isocast::field::nrrd::read_nrrd;
use support::{
    broken_files_are_refused, data_file, depth_bits, one_field_scene, renders_near, tmp,
};

const DIMS: [u32; 3] = [24, 22, 20];
// Exact in f32, as NIfTI stores the frame.
const SPACING: [f64; 3] = [1.0, 1.25, 0.75];
const ORIGIN: [f64; 3] = [5.0, -2.0, 1.0];
const CENTRE: [f64; 3] = [17.0, 9.0, 11.0];
const PRIMITIVE: &str = "[grid]\ndims = [24, 22, 20]\norigin = [5, -2, 1]\nspacing = [1, 1.25, 0.75]\n[fields]\nball = { sphere = { center = [17, 9, 11], radius = 9 } }\n";
const CAMERA: &[&str] = &[
    "--width", "40", "--height", "30", "--eye", "55,38,36", "--target", "17,9,11",
];

/// The sphere's distance at node (i, j, k) of the primitive's grid.
fn sphere_at(i: u32, j: u32, k: u32) -> f32 {
    let p = DVec3::from_array(ORIGIN)
        + DVec3::new(i as f64, j as f64, k as f64) * DVec3::from_array(SPACING);
    ((p - DVec3::from_array(CENTRE)).length() - 9.0) as f32
}

/// How a test file lays the sphere out: its dims, the grid node its index (a, b, c) holds, and
/// its frame.
struct Layout {
    dims: [u32; 3],
    node: fn([u32; 3]) -> [u32; 3],
    frame: Frame,
}

enum Frame {
    /// `srow_x`, `srow_y`, `srow_z`.
    Sform([[f32; 4]; 3]),
    /// quatern b, c, d; qoffset; pixdim 1..3; qfac.
    Qform([f32; 3], [f32; 3], [f32; 3], f32),
    /// pixdim 1..3 alone.
    Pixdim([f32; 3]),
}

/// Where a NIfTI version keeps the fields the tests write, and how wide it stores them.
struct Version {
    /// Bytes up to the data: the header and the extension flag.
    size: usize,
    magic: (usize, &'static [u8]),
    /// Where `datatype` (with `bitpix` after it), `dim`, `pixdim` (with `qfac` before it), `vox_offset`, `scl_slope`, `qform_code`,
    /// `sform_code`, `quatern` (then the offsets) and `srow_x` are.
    datatype: usize,
    dim: usize,
    pixdim: usize,
    vox_offset: usize,
    scl_slope: usize,
    qform_code: usize,
    sform_code: usize,
    quatern: usize,
    srow: usize,
    /// Bytes of a `dim` entry, of a float, of a form code.
    int: usize,
    float: usize,
    code: usize,
    /// Whether `vox_offset` is a float (NIfTI-1) or an integer.
    float_offset: bool,
}

/// NIfTI-1: 348 bytes, the extension flag, data at 352.
const NIFTI_1: Version = Version {
    size: 352,
    magic: (344, b"n+1\0"),
    datatype: 70,
    dim: 40,
    pixdim: 76,
    vox_offset: 108,
    scl_slope: 112,
    qform_code: 252,
    sform_code: 254,
    quatern: 256,
    srow: 280,
    int: 2,
    float: 4,
    code: 2,
    float_offset: true,
};

/// NIfTI-2 (540 bytes, the extension flag, data at 544): `nifti2.h`'s layout, the fields
/// widened to 64 bits and reordered.
const NIFTI_2: Version = Version {
    size: 544,
    magic: (4, b"n+2\0\r\n\x1a\n"),
    datatype: 12,
    dim: 16,
    pixdim: 104,
    vox_offset: 168,
    scl_slope: 176,
    qform_code: 344,
    sform_code: 348,
    quatern: 352,
    srow: 400,
    int: 8,
    float: 8,
    code: 4,
    float_offset: false,
};

/// A header of version `v` in either byte order, data type and bits per sample
/// `(datatype, bitpix)`: each number is written as its low `width` little-endian bytes,
/// reversed for a big-endian file.
fn header(
    v: &Version,
    dims: [u32; 3],
    (datatype, bitpix): (i16, i16),
    frame: &Frame,
    scale: (f32, f32),
    big: bool,
) -> Vec<u8> {
    let mut h = vec![0u8; v.size];
    let put = |h: &mut Vec<u8>, at: usize, value: i64, width: usize| {
        let mut b = value.to_le_bytes()[..width].to_vec();
        if big {
            b.reverse();
        }
        h[at..at + width].copy_from_slice(&b);
    };
    let float = |x: f32| {
        if v.float == 4 {
            i64::from(x.to_bits())
        } else {
            f64::from(x).to_bits() as i64
        }
    };
    put(&mut h, 0, v.size as i64 - 4, 4);
    h[v.magic.0..v.magic.0 + v.magic.1.len()].copy_from_slice(v.magic.1);
    put(&mut h, v.datatype, datatype.into(), 2);
    put(&mut h, v.datatype + 2, bitpix.into(), 2);
    let dim = [
        3,
        dims[0].into(),
        dims[1].into(),
        dims[2].into(),
        1,
        1,
        1,
        1,
    ];
    for (n, d) in dim.into_iter().enumerate() {
        put(&mut h, v.dim + v.int * n, d, v.int);
    }
    let (pixdim, qfac) = match frame {
        Frame::Sform(_) => ([1.0; 3], 1.0),
        Frame::Qform(_, _, p, q) => (*p, *q),
        Frame::Pixdim(p) => (*p, 1.0),
    };
    put(&mut h, v.pixdim, float(qfac), v.float);
    for (n, p) in pixdim.iter().enumerate() {
        put(&mut h, v.pixdim + v.float * (n + 1), float(*p), v.float);
    }
    let offset = if v.float_offset {
        float(v.size as f32)
    } else {
        v.size as i64
    };
    put(&mut h, v.vox_offset, offset, v.float);
    put(&mut h, v.scl_slope, float(scale.0), v.float);
    put(&mut h, v.scl_slope + v.float, float(scale.1), v.float);
    match frame {
        Frame::Sform(rows) => {
            put(&mut h, v.sform_code, 1, v.code);
            for (r, row) in rows.iter().enumerate() {
                for (c, x) in row.iter().enumerate() {
                    let at = v.srow + v.float * (4 * r + c);
                    put(&mut h, at, float(*x), v.float);
                }
            }
        }
        Frame::Qform(q, o, _, _) => {
            put(&mut h, v.qform_code, 1, v.code);
            for (n, x) in q.iter().chain(o).enumerate() {
                put(&mut h, v.quatern + v.float * n, float(*x), v.float);
            }
        }
        Frame::Pixdim(_) => {}
    }
    h
}

/// Writes `bytes` as `name` in `d` and reads it.
fn read_nifti_bytes(d: &std::path::Path, name: &str, bytes: &[u8]) -> isocast::Result<()> {
    std::fs::write(d.join(name), bytes).unwrap();
    read_nifti(&d.join(name), 1 << 20).map(|_| ())
}

/// The sphere as a float NIfTI file (`version` 1 or 2) laid out as `l` says.
fn sphere_file(l: &Layout, big: bool, version: u8) -> Vec<u8> {
    let v = if version == 2 { &NIFTI_2 } else { &NIFTI_1 };
    let mut f = header(v, l.dims, (16, 32), &l.frame, (0.0, 0.0), big);
    for c in 0..l.dims[2] {
        for b in 0..l.dims[1] {
            for a in 0..l.dims[0] {
                let [i, j, k] = (l.node)([a, b, c]);
                let v = sphere_at(i, j, k);
                f.extend(if big {
                    v.to_be_bytes()
                } else {
                    v.to_le_bytes()
                });
            }
        }
    }
    f
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut z = flate2::write::GzEncoder::new(vec![], flate2::Compression::fast());
    z.write_all(bytes).unwrap();
    z.finish().unwrap()
}

/// Each frame a writer may use puts every node where the primitive has it: the same depth map
/// bit for bit, plain and gzip-compressed, in either byte order.
#[test]
fn every_frame_renders_what_the_primitive_renders() {
    let d = tmp("nifti-frames");
    std::fs::write(d.join("prim.toml"), PRIMITIVE).unwrap();
    let want = depth_bits(&d, "prim.toml", CAMERA);
    assert!(
        want.iter().any(|&b| f32::from_bits(b).is_finite()),
        "the sphere is seen"
    );
    let [nx, ny, nz] = DIMS;
    let (o, s) = (ORIGIN.map(|x| x as f32), SPACING.map(|x| x as f32));
    let last = |n: u32| (n - 1) as f32;
    let layouts = [
        // The scanner's sform, axis-aligned.
        (
            "sform.nii",
            Layout {
                dims: DIMS,
                node: |n| n,
                frame: Frame::Sform([
                    [s[0], 0.0, 0.0, o[0]],
                    [0.0, s[1], 0.0, o[1]],
                    [0.0, 0.0, s[2], o[2]],
                ]),
            },
        ),
        // RAS against LPS: x and y run backwards (a qform turned 180° about z).
        (
            "qform-flipped.nii",
            Layout {
                dims: DIMS,
                node: |[a, b, c]| [DIMS[0] - 1 - a, DIMS[1] - 1 - b, c],
                frame: Frame::Qform(
                    [0.0, 0.0, 1.0],
                    [o[0] + s[0] * last(nx), o[1] + s[1] * last(ny), o[2]],
                    s,
                    1.0,
                ),
            },
        ),
        // qfac −1 flips the third axis.
        (
            "qfac.nii",
            Layout {
                dims: DIMS,
                node: |[a, b, c]| [a, b, DIMS[2] - 1 - c],
                frame: Frame::Qform(
                    [0.0, 0.0, 0.0],
                    [o[0], o[1], o[2] + s[2] * last(nz)],
                    s,
                    -1.0,
                ),
            },
        ),
        // A sagittal series: the first index axis runs along y, the second along −x.
        (
            "sform-permuted.nii",
            Layout {
                dims: [ny, nx, nz],
                node: |[a, b, c]| [DIMS[0] - 1 - b, a, c],
                frame: Frame::Sform([
                    [0.0, -s[0], 0.0, o[0] + s[0] * last(nx)],
                    [s[1], 0.0, 0.0, o[1]],
                    [0.0, 0.0, s[2], o[2]],
                ]),
            },
        ),
    ];
    let mut names = vec![];
    for (name, l) in &layouts {
        for version in [1, 2] {
            let name = name.replace(".nii", &format!("-v{version}.nii"));
            let f = sphere_file(l, false, version);
            std::fs::write(d.join(&name), &f).unwrap();
            std::fs::write(d.join(format!("{name}.gz")), gzip(&f)).unwrap();
            let big = name.replace(".nii", "-be.nii");
            std::fs::write(d.join(&big), sphere_file(l, true, version)).unwrap();
            names.extend([format!("{name}.gz"), name, big]);
        }
    }
    // The same files as `.hdr`/`.img` pairs: the header with the pair's magic and the data
    // from byte 0 of the `.img`; plain, and both files gzip-compressed.
    for (name, l) in &layouts {
        for (version, v) in [(1, &NIFTI_1), (2, &NIFTI_2)] {
            let f = sphere_file(l, false, version);
            let (mut hdr, img) = (f[..v.size].to_vec(), &f[v.size..]);
            hdr[v.magic.0 + 1] = b'i';
            hdr[v.vox_offset..v.vox_offset + v.float].fill(0);
            let stem = name.replace(".nii", &format!("-v{version}-pair"));
            std::fs::write(d.join(format!("{stem}.hdr")), &hdr).unwrap();
            std::fs::write(d.join(format!("{stem}.img")), img).unwrap();
            std::fs::write(d.join(format!("{stem}-gz.hdr.gz")), gzip(&hdr)).unwrap();
            std::fs::write(d.join(format!("{stem}-gz.img.gz")), gzip(img)).unwrap();
            names.extend([format!("{stem}.hdr"), format!("{stem}-gz.hdr.gz")]);
        }
    }
    for name in &names {
        let scene = one_field_scene(&d, "file", name);
        assert_eq!(depth_bits(&d, &scene, CAMERA), want, "{name}");
    }
    // A pair's header without its image, with a single file's magic, or with a short image.
    let f = sphere_file(&layouts[0].1, false, 1);
    let mut hdr = f[..NIFTI_1.size].to_vec();
    hdr[NIFTI_1.magic.0 + 1] = b'i';
    hdr[NIFTI_1.vox_offset..NIFTI_1.vox_offset + 4].fill(0);
    std::fs::write(d.join("alone.hdr"), &hdr).unwrap();
    std::fs::write(d.join("single.hdr"), &f[..NIFTI_1.size]).unwrap();
    std::fs::write(d.join("single.img"), &f[NIFTI_1.size..]).unwrap();
    std::fs::write(d.join("short.hdr"), &hdr).unwrap();
    std::fs::write(d.join("short.img"), &f[NIFTI_1.size..NIFTI_1.size + 1000]).unwrap();
    for (name, file, word) in [
        ("alone.hdr", "alone.hdr", "no .img"),
        ("single.hdr", "single.hdr", "single .nii file"),
        ("short.hdr", "short.img", "truncated"),
    ] {
        let err = read_nifti(&d.join(name), 1 << 30).unwrap_err().to_string();
        assert!(err.contains(file) && err.contains(word), "{name}: {err}");
    }
    // Voxel sizes alone (no sform or qform): the grid starts at the world origin.
    let l = Layout {
        dims: DIMS,
        node: |n| n,
        frame: Frame::Pixdim(s),
    };
    std::fs::write(d.join("pixdim.nii"), sphere_file(&l, false, 1)).unwrap();
    let vol = read_nifti(&d.join("pixdim.nii"), 1 << 30).unwrap();
    assert_eq!(
        (vol.frame.origin, vol.frame.spacing),
        (DVec3::ZERO, DVec3::from_array(SPACING))
    );
    assert_eq!(vol.dims, UVec3::from_array(DIMS));
}

/// `scl_slope` and `scl_inter` apply to every integer type; a zero slope means none.
#[test]
fn samples_are_scaled_as_the_header_says() {
    let d = tmp("nifti-scale");
    let frame = Frame::Pixdim([1.0; 3]);
    let values: [i64; 8] = [0, 1, 2, 3, 7, 50, 100, 127];
    for (datatype, bitpix, bytes) in [
        (2i16, 8i16, 1usize),
        (256, 8, 1),
        (4, 16, 2),
        (512, 16, 2),
        (8, 32, 4),
        (768, 32, 4),
        (1024, 64, 8),
        (1280, 64, 8),
    ] {
        for ((slope, inter), version) in [(0.0f32, 0.0f32), (2.0, -3.0), (0.5, 10.0)]
            .into_iter()
            .flat_map(|s| [(s, 1), (s, 2)])
        {
            let v = if version == 2 { &NIFTI_2 } else { &NIFTI_1 };
            let mut f = header(
                v,
                [2, 2, 2],
                (datatype, bitpix),
                &frame,
                (slope, inter),
                false,
            );
            for v in values {
                f.extend(&v.to_le_bytes()[..bytes]);
            }
            let name = format!("t{datatype}-{slope}-v{version}.nii");
            std::fs::write(d.join(&name), &f).unwrap();
            let vol = read_nifti(&d.join(&name), 1 << 30).unwrap();
            let want: Vec<f32> = values
                .iter()
                .map(|&v| {
                    if slope == 0.0 {
                        v as f32
                    } else {
                        v as f32 * slope + inter
                    }
                })
                .collect();
            assert_eq!(
                vol.data, want,
                "NIfTI-{version}, datatype {datatype}, slope {slope}, inter {inter}"
            );
        }
    }
}

/// pynrrd's test ball as NIfTI (RAS: its x and y axes run backwards) is the same samples as its
/// NRRD ball (identity frame), each at its own world position.
#[test]
fn pynrrds_nifti_ball_is_its_nrrd_ball_in_its_own_frame() {
    let (Some(nii), Some(nrrd)) = (
        data_file("pynrrd/BallBinary30x30x30.nii.gz"),
        data_file("pynrrd/BallBinary30x30x30.nrrd"),
    ) else {
        return;
    };
    let a = read_nifti(&nii, 1 << 30).unwrap();
    let b = read_nrrd(&nrrd, 1 << 30).unwrap();
    assert_eq!(a.dims, b.dims);
    assert_eq!(a.frame.spacing, DVec3::ONE);
    assert!(a.frame.is_axis_aligned());
    // Node 29 along the file's reversed x and y is at world −29: the grid starts there.
    assert_eq!(a.frame.origin, DVec3::new(-29.0, -29.0, 0.0));
    assert_eq!(b.frame.origin, DVec3::ZERO);
    let n = a.dims.x;
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                assert_eq!(
                    a.value(i, j, k),
                    b.value(n - 1 - i, n - 1 - j, k),
                    "node ({i}, {j}, {k})"
                );
            }
        }
    }
    // Both files store the inside as 257 (the bytes 1, 1), the outside as 0.
    assert!(a.data.iter().all(|&v| v == 0.0 || v == 257.0), "two values");
    assert!(
        a.data.contains(&0.0) && a.data.contains(&257.0),
        "both sides"
    );
}

#[test]
fn broken_nifti_files_exit_2_naming_the_file() {
    let d = tmp("nifti-broken");
    let frame = Frame::Pixdim([1.0; 3]);
    let good = |dims: [u32; 3]| {
        let mut f = header(&NIFTI_1, dims, (16, 32), &frame, (0.0, 0.0), false);
        f.extend(std::iter::repeat_n(
            0u8,
            4 * (dims[0] * dims[1] * dims[2]) as usize,
        ));
        f
    };
    let patch = |mut f: Vec<u8>, patches: &[(usize, &[u8])]| {
        for (at, bytes) in patches {
            f[*at..at + bytes.len()].copy_from_slice(bytes);
        }
        f
    };
    let with = |patches: &[(usize, &[u8])]| patch(good([2, 2, 2]), patches);
    let good_2 = || {
        let mut f = header(&NIFTI_2, [2, 2, 2], (16, 32), &frame, (0.0, 0.0), false);
        f.extend([0u8; 32]);
        f
    };
    let with_2 = |patches: &[(usize, &[u8])]| patch(good_2(), patches);
    // A NIfTI-2 header asking for `n`³ nodes.
    let cube_2 = |n: i64| {
        let b = n.to_le_bytes();
        with_2(&[(24, &b), (32, &b), (40, &b)])
    };
    assert!(read_nifti_bytes(&d, "v2-good.nii", &good_2()).is_ok());
    let i16le = |v: i16| v.to_le_bytes();
    let mut nan = good([2, 2, 2]);
    nan[352 + 8..352 + 12].copy_from_slice(&f32::NAN.to_le_bytes());
    let flat = {
        let r = Frame::Sform([
            [1.0, 2.0, 0.0, 0.0],
            [1.0, 2.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]);
        let mut f = header(&NIFTI_1, [2, 2, 2], (16, 32), &r, (0.0, 0.0), false);
        f.extend([0u8; 32]);
        f
    };
    // The gzip checksum is wrong: found only by reading the stream to its end.
    let mut bad_gz = gzip(&good([2, 2, 2]));
    let at = bad_gz.len() - 8;
    bad_gz[at] ^= 0xff;
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty.nii", vec![], "shorter than a NIfTI header"),
        ("short.nii", good([2, 2, 2])[..200].to_vec(), "header"),
        (
            "notnifti.nii",
            b"P5\n2 2\n255\n".repeat(40),
            "not a NIfTI file",
        ),
        ("nifti2.nii", with(&[(0, &540i32.to_le_bytes())]), "NIfTI-2"),
        (
            "v2-short.nii",
            good_2()[..300].to_vec(),
            "shorter than a NIfTI-2",
        ),
        ("v2-magic.nii", with_2(&[(4, b"xyz\0")]), "NIfTI-2"),
        ("v2-pair.nii", with_2(&[(4, b"ni2\0")]), ".hdr/.img"),
        (
            "v2-axes.nii",
            with_2(&[(16, &9i64.to_le_bytes())]),
            "1 to 7",
        ),
        (
            "v2-zero.nii",
            with_2(&[(32, &0i64.to_le_bytes())]),
            "axis of 0",
        ),
        (
            "v2-negative.nii",
            with_2(&[(24, &i64::MIN.to_le_bytes())]),
            "axis of",
        ),
        ("v2-huge.nii", cube_2(1 << 40), "65536 nodes"),
        ("v2-memory.nii", cube_2(60000), "memory"),
        (
            "v2-offset.nii",
            with_2(&[(168, &352i64.to_le_bytes())]),
            "at least 544",
        ),
        (
            "v2-extensions.nii",
            with_2(&[(168, &i64::MAX.to_le_bytes())]),
            "extensions",
        ),
        (
            "v2-complex.nii",
            with_2(&[(12, &i16le(1792))]),
            "Complex128",
        ),
        (
            "v2-nan-frame.nii",
            with_2(&[(112, &f64::NAN.to_le_bytes())]),
            "non-finite",
        ),
        ("pair.nii", with(&[(344, b"ni1\0")]), ".hdr/.img"),
        ("magic.nii", with(&[(344, b"xyz\0")]), "NIfTI-1"),
        ("dims2d.nii", with(&[(40, &i16le(2))]), "3D volume"),
        (
            "volumes.nii",
            with(&[(40, &i16le(4)), (48, &i16le(2))]),
            "3D volume",
        ),
        ("flat.nii", with(&[(42, &i16le(1))]), "2 to"),
        (
            "huge.nii",
            with(&[
                (42, &i16le(30000)),
                (44, &i16le(30000)),
                (46, &i16le(30000)),
            ]),
            "memory",
        ),
        ("complex.nii", with(&[(70, &i16le(32))]), "Complex64"),
        ("rgb.nii", with(&[(70, &i16le(128))]), "Rgb24"),
        ("bitpix.nii", with(&[(72, &i16le(16))]), "bitpix"),
        (
            "offset.nii",
            with(&[(108, &100f32.to_le_bytes())]),
            "vox_offset",
        ),
        (
            "extensions.nii",
            with(&[(108, &1e9f32.to_le_bytes())]),
            "extensions",
        ),
        (
            "truncated.nii",
            good([2, 2, 2])[..352 + 20].to_vec(),
            "truncated",
        ),
        ("badgz.nii.gz", bad_gz, "gzip"),
        ("nan.nii", nan, "finite"),
        (
            "inframe.nii",
            with(&[(80, &f32::NAN.to_le_bytes())]),
            "non-finite",
        ),
        ("flatframe.nii", flat, "span no volume"),
    ];
    broken_files_are_refused(&d, &cases, "nii");
}

/// An oblique series: the grid turned 30° about (1, 1, 1), by its sform and by its qform. The
/// sphere it samples renders where the primitive's grid puts it: the depths differ by the
/// interpolation on two different grids only (about 0.06 voxels on this sphere), as they do
/// for an axis-aligned grid shifted by half a voxel, and the same pixels are hit but at the
/// outline.
#[test]
fn an_oblique_frame_renders_where_the_surface_is() {
    let d = tmp("nifti-oblique");
    // A grid that holds the whole sphere (PRIMITIVE's cuts it at its top).
    let prim = "[grid]\ndims = [32, 32, 32]\norigin = [1, -7, -5]\n[fields]\nball = { sphere = { center = [17, 9, 11], radius = 9 } }\n";
    std::fs::write(d.join("prim.toml"), prim).unwrap();
    let want = depth_bits(&d, "prim.toml", CAMERA);
    let half = std::f64::consts::PI / 12.0; // half of 30°
    let axis = DVec3::ONE.normalize();
    let q = axis * half.sin();
    let rot = glam::DMat3::from_axis_angle(axis, 2.0 * half);
    let n = 30u32;
    let c = DVec3::from_array(CENTRE);
    // The grid's centre is off the sphere's, so that a wrong rotation moves the sphere.
    let off = DVec3::new(3.0, -2.0, 1.0);
    let shift = |r: glam::DMat3| c + off - r * DVec3::splat((n - 1) as f64 / 2.0);
    // Node (i, j, k) at `origin + R (i, j, k)`, and the sphere's distance there.
    let file = |frame: &Frame, r: glam::DMat3| {
        let mut f = header(&NIFTI_1, [n; 3], (16, 32), frame, (0.0, 0.0), false);
        let o = shift(r);
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let p = o + r * DVec3::new(i as f64, j as f64, k as f64);
                    f.extend((((p - c).length() - 9.0) as f32).to_le_bytes());
                }
            }
        }
        f
    };
    // The rotation as NIfTI stores it, in f32: the frame read back is that one.
    let r32 = glam::DMat3::from_cols_array(&rot.to_cols_array().map(|v| v as f32 as f64));
    let o = shift(r32).as_vec3();
    let row = |a: usize| {
        let m = r32.transpose();
        [
            m.col(a).x as f32,
            m.col(a).y as f32,
            m.col(a).z as f32,
            o[a],
        ]
    };
    let sform = Frame::Sform([row(0), row(1), row(2)]);
    std::fs::write(d.join("sform.nii"), file(&sform, r32)).unwrap();
    // The qform's rotation is made from its quaternion: sample on that one.
    let (b, cq, dq) = (q.x as f32, q.y as f32, q.z as f32);
    let rq = {
        let (b, c, d) = (b as f64, cq as f64, dq as f64);
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        glam::DMat3::from_quat(glam::DQuat::from_xyzw(b, c, d, a))
    };
    let oq = shift(rq).as_vec3();
    let qform = Frame::Qform([b, cq, dq], [oq.x, oq.y, oq.z], [1.0; 3], 1.0);
    std::fs::write(d.join("qform.nii"), file(&qform, rq)).unwrap();
    // The same sphere on an axis-aligned grid half a voxel off the primitive's: the error bound.
    let aligned = Frame::Sform([
        [1.0, 0.0, 0.0, 4.5],
        [0.0, 1.0, 0.0, -2.5],
        [0.0, 0.0, 1.0, 0.5],
    ]);
    let mut f = header(&NIFTI_1, [n; 3], (16, 32), &aligned, (0.0, 0.0), false);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = DVec3::new(4.5 + i as f64, -2.5 + j as f64, 0.5 + k as f64);
                f.extend((((p - c).length() - 9.0) as f32).to_le_bytes());
            }
        }
    }
    std::fs::write(d.join("shifted.nii"), f).unwrap();

    renders_near(
        &d,
        &["sform.nii", "qform.nii"],
        "shifted.nii",
        &want,
        CAMERA,
    );
}
