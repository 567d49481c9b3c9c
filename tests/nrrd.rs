//! NRRD volumes: the writer and reader round-trip exactly; every supported layout (attached and
//! detached, raw and gzip, each type, either endianness, skips, multi-file lists) renders what
//! the same field gives as a primitive; broken files exit 2 with a message naming the file; and
//! the skull CT converted from INR to NRRD renders the same (skipped without the data).

mod support;

use std::io::Write;

use glam::DVec3;
use isocast::field::Volume;
use isocast::field::nrrd::{Encoding, read_nrrd, write_nrrd, write_nrrd_with};
use support::ball::{
    DIMS, assert_same_volume, be_f64, each_renders, every_integer_type_reads_back, gzip, le_f32,
    primitive_depth, sphere, turned,
};
use support::{data_file, depth_bits, isocast, one_field_scene, scene_is_refused, tmp};

#[test]
fn write_then_read_gives_the_volume_back() {
    let d = tmp("nrrd-roundtrip");
    let vol = sphere();
    for (name, enc) in [
        ("raw.nrrd", Encoding::Raw),
        ("gz.nrrd", Encoding::Gzip),
        ("bz2.nrrd", Encoding::Bzip2),
    ] {
        let path = d.join(name);
        write_nrrd_with(&path, &vol, enc).unwrap();
        assert_same_volume(&read_nrrd(&path, 1 << 30).unwrap(), &vol, name);
    }
    let raw = std::fs::metadata(d.join("raw.nrrd")).unwrap().len();
    let gz = std::fs::metadata(d.join("gz.nrrd")).unwrap().len();
    let bz = std::fs::metadata(d.join("bz2.nrrd")).unwrap().len();
    assert!(
        raw > 4 * vol.data.len() as u64 && gz < raw && bz < raw,
        "{raw} {gz} {bz}"
    );
    // A volume whose samples do not match its dims is not written.
    let mut short = vol.clone();
    short.data.pop();
    assert!(write_nrrd(&d.join("short.nrrd"), &short).is_err());
}

/// Every layout of the same samples renders what the primitive renders, bit for bit.
#[test]
fn every_layout_renders_what_the_primitive_renders() {
    let d = tmp("nrrd-layouts");
    let vol = sphere();
    let want = primitive_depth(&d);

    write_nrrd(&d.join("written.nrrd"), &vol).unwrap();
    write_nrrd_with(&d.join("written-gz.nrrd"), &vol, Encoding::Gzip).unwrap();

    let geometry = "space: right-anterior-superior\nspace directions: (1,0,0) (0,1.25,0) (0,0,0.8)\nspace origin: (5,-2,1)\n";
    let le = le_f32(&vol.data);
    let be_f64 = be_f64(&vol.data);
    let mut files: Vec<(&str, Vec<u8>)> = vec![];

    // Attached gzip, written by hand, with comments, key/value lines and CRLF line ends.
    let mut h = format!(
        "NRRD0004\r\n# by hand\r\ntype: float\r\ndimension: 3\r\nsizes: 24 22 20\r\n{}endian: little\r\nencoding: gz\r\nmodality:=CT\r\n\r\n",
        geometry.replace('\n', "\r\n")
    )
    .into_bytes();
    h.extend(gzip(&le));
    files.push(("crlf.nrrd", h));

    // Detached: big-endian doubles in a subfolder, 4D with a leading axis of size 1.
    std::fs::create_dir_all(d.join("data")).unwrap();
    std::fs::write(d.join("data/ball.f64"), &be_f64).unwrap();
    files.push((
        "doubles.nhdr",
        b"NRRD0005\ntype: double\ndimension: 4\nsizes: 1 24 22 20\nspace dimension: 3\nspace directions: none (1,0,0) (0,1.25,0) (0,0,0.8)\nspace origin: (5,-2,1)\nendian: big\nencoding: raw\ndata file: data/ball.f64\n"
            .to_vec(),
    ));

    // Detached raw after a text preamble (line skip) and a few bytes (byte skip).
    let mut pre = b"some tool's header\nsecond line\nXYZ".to_vec();
    pre.extend(&le);
    std::fs::write(d.join("skips.raw"), &pre).unwrap();
    files.push((
        "skips.nhdr",
        format!("NRRD0004\ntype: float\ndimension: 3\nsizes: 24 22 20\n{geometry}endian: little\nencoding: raw\nline skip: 2\nbyte skip: 3\ndatafile: skips.raw\n").into_bytes(),
    ));

    // Attached raw with byte skip -1: the data is the file's last bytes, whatever precedes.
    let mut end = format!(
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 24 22 20\n{geometry}endian: little\nencoding: raw\nbyte skip: -1\n\npadding"
    )
    .into_bytes();
    end.extend(&le);
    files.push(("at-end.nrrd", end));

    // One gzip file per z slice, by LIST and by a printf pattern.
    let slice = (DIMS[0] * DIMS[1]) as usize;
    let mut list = format!(
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 24 22 20\n{geometry}endian: little\nencoding: gzip\ndata file: LIST\n"
    );
    for (k, s) in vol.data.chunks(slice).enumerate() {
        std::fs::write(d.join(format!("slice{k:03}.gz")), gzip(&le_f32(s))).unwrap();
        list += &format!("slice{k:03}.gz\n");
    }
    files.push(("list.nhdr", list.into_bytes()));
    files.push((
        "pattern.nhdr",
        format!("NRRD0004\ntype: float\ndimension: 3\nsizes: 24 22 20\n{geometry}endian: little\nencoding: gzip\ndata file: slice%03d.gz 0 19 1 2\n").into_bytes(),
    ));

    // The frame LPS-style writers use: the first index axis runs along −y, the second along
    // +x. Reordered on load, every node lands where it was, so the picture is the same.
    let (nx, ny, nz) = (DIMS[0], DIMS[1], DIMS[2]);
    let mut h = format!(
        "NRRD0004\ntype: float\ndimension: 3\nsizes: {ny} {nx} {nz}\nspace: left-posterior-superior\nspace directions: (0,-1.25,0) (1,0,0) (0,0,0.8)\nspace origin: (5,{},1)\nendian: little\nencoding: raw\n\n",
        -2.0 + 1.25 * (ny - 1) as f64
    )
    .into_bytes();
    h.extend(le_f32(&turned(&vol)));
    files.push(("flipped-permuted.nrrd", h));

    each_renders(&d, &["written.nrrd", "written-gz.nrrd"], &files, &want);
}

/// Each integer type decodes to its value, in either byte order.
#[test]
fn every_sample_type_decodes() {
    let d = tmp("nrrd-types");
    let types = [
        ("uchar", 1, false),
        ("signed char", 1, true),
        ("ushort", 2, false),
        ("short", 2, true),
        ("unsigned int", 4, false),
        ("int32", 4, true),
    ];
    every_integer_type_reads_back(&types, |ty, big, samples| {
        let mut bytes = format!(
            "NRRD0004\ntype: {ty}\ndimension: 3\nsizes: 2 2 2\nendian: {}\nencoding: raw\n\n",
            if big { "big" } else { "little" }
        )
        .into_bytes();
        bytes.extend(samples);
        let path = d.join("t.nrrd");
        std::fs::write(&path, &bytes).unwrap();
        read_nrrd(&path, 1 << 20).unwrap()
    });
    // `spacings` give the spacing when there are no space directions.
    std::fs::write(
        d.join("s.nrrd"),
        b"NRRD0001\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspacings: 0.5 2 3\nencoding: raw\n\n\x01\x02\x03\x04\x05\x06\x07\x08",
    )
    .unwrap();
    let vol = read_nrrd(&d.join("s.nrrd"), 1 << 20).unwrap();
    assert_eq!(vol.frame.spacing, DVec3::new(0.5, 2.0, 3.0));
    assert_eq!(vol.data, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
}

fn header(fields: &str) -> String {
    format!("NRRD0004\ntype: float\ndimension: 3\nendian: little\n{fields}")
}

fn attached(fields: &str, data: &[u8]) -> Vec<u8> {
    let mut b = header(fields).into_bytes();
    b.push(b'\n');
    b.extend(data);
    b
}

#[test]
fn broken_nrrd_files_exit_2_naming_the_file() {
    let d = tmp("nrrd-broken");
    let good = le_f32(&[1.0f32; 8]);
    let raw = "sizes: 2 2 2\nencoding: raw\n";
    let gz = "sizes: 2 2 2\nencoding: gzip\n";
    let mut nan = good.clone();
    nan[12..16].copy_from_slice(&f32::NAN.to_le_bytes());
    let mut inf = good.clone();
    inf[0..4].copy_from_slice(&f32::INFINITY.to_le_bytes());
    let stream = gzip(&good);
    let mut bad_crc = stream.clone();
    let at = bad_crc.len() - 8;
    bad_crc[at] ^= 0xff;
    // 128 MiB of zeros in a little over 100 KiB, for sizes that need 32 bytes.
    let bomb = {
        let mut z = flate2::write::GzEncoder::new(vec![], flate2::Compression::best());
        let zeros = vec![0u8; 1 << 20];
        for _ in 0..128 {
            z.write_all(&zeros).unwrap();
        }
        z.finish().unwrap()
    };
    // 8 MiB of zeros as bzip2.
    let bz_bomb = {
        let mut z = bzip2::write::BzEncoder::new(vec![], bzip2::Compression::best());
        z.write_all(&vec![0u8; 8 << 20]).unwrap();
        z.finish().unwrap()
    };
    std::fs::create_dir_all(d.join("folder")).unwrap();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty.nrrd", vec![], "empty"),
        ("notnrrd.nrrd", b"P5\n2 2\n255\n".to_vec(), "not an NRRD"),
        ("version.nrrd", b"NRRD0009\n".to_vec(), "version"),
        ("truncated.nrrd", attached(raw, &good[..27]), "truncated"),
        ("long.nrrd", attached(raw, &[&good[..], b"xx"].concat()), "exactly"),
        ("noblank.nrrd", header(raw).into_bytes(), "blank line"),
        ("nosizes.nrrd", attached("encoding: raw\n", &good), "'sizes'"),
        ("noencoding.nrrd", attached("sizes: 2 2 2\n", &good), "'encoding'"),
        (
            "noendian.nrrd",
            attached_no_endian("sizes: 2 2 2\nencoding: raw\n", &good),
            "endian",
        ),
        (
            "type.nrrd",
            attached_typed("long double", raw, &good),
            "type",
        ),
        ("ascii.nrrd", attached("sizes: 2 2 2\nencoding: ascii\n", &good), "not read"),
        ("bzcorrupt.nrrd", attached("sizes: 2 2 2\nencoding: bzip2\n", &good), "bzip2"),
        ("bzbomb.nrrd", attached("sizes: 2 2 2\nencoding: bzip2\n", &bz_bomb), "more than"),
        ("zstd.nrrd", attached("sizes: 2 2 2\nencoding: zstd\n", &good), "unknown encoding"),
        ("twice.nrrd", attached("dimension: 2\n", &good), "twice"),
        (
            "dim2.nrrd",
            [&b"NRRD0004\ntype: float\ndimension: 2\nsizes: 4 2\nencoding: raw\nendian: little\n\n"[..], &good].concat(),
            "3D",
        ),
        ("sizes0.nrrd", attached("sizes: 2 0 2\nencoding: raw\n", &good), "positive"),
        (
            "overflow.nrrd",
            attached("sizes: 4294967296 4294967296 4294967296\nencoding: raw\n", &good),
            "65536",
        ),
        (
            "toobig.nrrd",
            attached("sizes: 99999999999999999999 2 2\nencoding: raw\n", &good),
            "sizes",
        ),
        (
            "huge.nrrd",
            attached("sizes: 65536 65536 65536\nencoding: raw\n", &good),
            "memory",
        ),
        (
            "spacing0.nrrd",
            attached(&format!("{raw}spacings: 1 0 1\n"), &good),
            "spacings",
        ),
        (
            "spacingneg.nrrd",
            attached(&format!("{raw}spacings: 1 1 -2\n"), &good),
            "spacings",
        ),
        (
            "spacingnan.nrrd",
            attached(&format!("{raw}spacings: nan 1 1\n"), &good),
            "spacings",
        ),
        (
            "twice-x.nrrd",
            attached(
                &format!("{raw}space directions: (-1,0,0) (2,0,0) (0,0,1)\n"),
                &good,
            ),
            "span no volume",
        ),
        (
            "zerodir.nrrd",
            attached(&format!("{raw}space directions: (0,0,0) (0,1,0) (0,0,1)\n"), &good),
            "span no volume",
        ),
        ("nan.nrrd", attached(raw, &nan), "finite"),
        ("inf.nrrd", attached(raw, &inf), "finite"),
        ("gztrunc.nrrd", attached(gz, &stream[..stream.len() / 2]), "truncated"),
        ("gzcorrupt.nrrd", attached(gz, b"this is not gzip at all"), "gzip"),
        ("gzcrc.nrrd", attached(gz, &bad_crc), "gzip"),
        ("bomb.nrrd", attached(gz, &bomb), "more than"),
        // Byte skip -1 with compression: the data is the stream's last bytes.
        (
            "skipgzshort.nrrd",
            attached(&format!("{gz}byte skip: -1\n"), &gzip(&good[..20])),
            "truncated",
        ),
        (
            "skipgzbomb.nrrd",
            attached(&format!("{gz}byte skip: -1\n"), &bomb),
            "more than",
        ),
        ("unknown.nrrd", attached(&format!("{raw}spacing: 1 1 1\n"), &good), "unknown field"),
        ("nodata.nhdr", header(&format!("{raw}data file: missing.raw\n")).into_bytes(), "missing.raw"),
        ("dirdata.nhdr", header(&format!("{raw}data file: folder\n")).into_bytes(), "directory"),
        (
            "list.nhdr",
            header(&format!("{raw}data file: LIST\nnodata.nhdr\n")).into_bytes(),
            "files",
        ),
    ];
    for (name, bytes, word) in &cases {
        std::fs::write(d.join(name), bytes).unwrap();
        let scene = one_field_scene(&d, "file", name);
        let start = std::time::Instant::now();
        let o = isocast(&["info", &scene], &d);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(name) && err.contains(word),
            "{name}: the message names the file and says '{word}': {err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "{name}: one line: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(start.elapsed().as_secs() < 5, "{name} is refused quickly");
    }
    std::fs::create_dir_all(d.join("dir.nrrd")).unwrap();
    let scene = one_field_scene(&d, "file", "dir.nrrd");
    let o = isocast(&["info", &scene], &d);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err.contains("dir.nrrd") && err.contains("directory"),
        "{err}"
    );

    // A file within the budget is refused when --max-memory says it is not.
    let vol = sphere();
    write_nrrd(&d.join("ball.nrrd"), &vol).unwrap();
    let scene = one_field_scene(&d, "file", "ball.nrrd");
    let o = isocast(&["info", &scene, "--max-memory", "0"], &d);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("memory budget"));
    // Layout keys belong to raw files only.
    let text = "[fields]\nv = { file = \"ball.nrrd\", type = \"u8\" }\n";
    scene_is_refused(&d, "info", "keys.toml", text, "fields.v.type");
}

fn attached_no_endian(fields: &str, data: &[u8]) -> Vec<u8> {
    let mut b = format!("NRRD0004\ntype: float\ndimension: 3\n{fields}\n").into_bytes();
    b.extend(data);
    b
}

fn attached_typed(ty: &str, fields: &str, data: &[u8]) -> Vec<u8> {
    let mut b =
        format!("NRRD0004\ntype: {ty}\ndimension: 3\nendian: little\n{fields}\n").into_bytes();
    b.extend(data);
    b
}

#[test]
fn the_skull_as_nrrd_renders_as_the_inr_does() {
    let Some(skull) = data_file("skull.inr") else {
        return;
    };
    let d = tmp("nrrd-skull");
    let vol = Volume::read_inr(&skull, 1 << 30).unwrap();
    write_nrrd_with(&d.join("skull.nrrd"), &vol, Encoding::Gzip).unwrap();
    let render = |file: &str| {
        std::fs::write(
            d.join("s.toml"),
            format!("[fields]\nscan = {{ file = \"{file}\", iso = 2.9, inside = \"above\" }}\n"),
        )
        .unwrap();
        depth_bits(&d, "s.toml", &["--width", "96", "--height", "96"])
    };
    let from_inr = render(&skull.display().to_string());
    let from_nrrd = render("skull.nrrd");
    assert!(
        from_inr
            .iter()
            .filter(|&&b| f32::from_bits(b).is_finite())
            .count()
            > 1000,
        "the skull is seen"
    );
    assert_eq!(from_nrrd, from_inr);
}

/// pynrrd's own test files: a binary ball (0 outside, 257 inside) in every layout pynrrd reads,
/// bzip2 and gzip data behind `byte skip: -1` included, renders the same depth map bit for bit;
/// the two files pynrrd refuses are refused.
#[test]
fn pynrrds_test_files_read_as_pynrrd_reads_them() {
    let Some(plain) = data_file("pynrrd/BallBinary30x30x30.nrrd") else {
        return;
    };
    let dir = plain.parent().unwrap();
    let d = tmp("nrrd-pynrrd");
    let scene = |file: &str| {
        let name = format!("{file}.toml");
        let path = dir.join(file);
        let text = format!(
            "[fields]\nball = {{ file = \"{}\", iso = 0.5, inside = \"above\" }}\n",
            path.display()
        );
        std::fs::write(d.join(&name), text).unwrap();
        name
    };
    let want = depth_bits(&d, &scene("BallBinary30x30x30.nrrd"), &[]);
    let seen = want
        .iter()
        .filter(|&&b| f32::from_bits(b).is_finite())
        .count();
    assert!(seen > want.len() / 20, "the ball is seen ({seen} pixels)");
    for file in [
        "BallBinary30x30x30_gz.nrrd",
        "BallBinary30x30x30_bz2.nrrd",
        "BallBinary30x30x30_gz_byteskip_minus_one.nrrd",
        "BallBinary30x30x30_gz_lineskip.nrrd",
        "BallBinary30x30x30.nhdr",
        "BallBinary30x30x30_byteskip_minus_one.nhdr",
        "BallBinary30x30x30_byteskip_minus_one_nifti.nhdr",
    ] {
        assert_eq!(depth_bits(&d, &scene(file), &[]), want, "{file}");
    }
    for (file, word) in [
        ("BallBinary30x30x30_byteskip_minus_five.nhdr", "byte skip"),
        ("BallBinary30x30x30_nifti.nhdr", "gzip"),
    ] {
        let o = isocast(
            &["render", &scene(file), "--width", "8", "--height", "8"],
            &d,
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{file}: {err}");
        assert!(err.contains(file) && err.contains(word), "{file}: {err}");
    }
}

/// `info` shows a rotated grid's axes (spacing alone hides the rotation) and prints no axes
/// line for a grid along the world's axes.
#[test]
fn info_shows_a_rotated_grids_axes() {
    let d = tmp("nrrd-info-axes");
    let samples: Vec<u8> = (0..4 * 4 * 4).map(|i: u32| (i * 7 % 251) as u8).collect();
    for (name, directions, axes) in [
        (
            "rotated.nrrd",
            "(0.6,0.8,0) (-1.6,1.2,0) (0,0,0.5)",
            Some(
                "axes         i (0.6, 0.8, 0), j (-1.6, 1.2, 0), k (0, 0, 0.5) (world step per node)",
            ),
        ),
        ("aligned.nrrd", "(1,0,0) (0,2,0) (0,0,0.5)", None),
    ] {
        let mut bytes = format!(
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4 4\nspace: right-anterior-superior\nspace directions: {directions}\nspace origin: (1,2,3)\nencoding: raw\n\n"
        )
        .into_bytes();
        bytes.extend(&samples);
        std::fs::write(d.join(name), bytes).unwrap();
        let scene = one_field_scene(&d, "file", name);
        let o = isocast(&["info", &scene, "--iso", "100"], &d);
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let line = out.lines().find(|l| l.starts_with("axes"));
        assert_eq!(line, axes, "{name}: {out}");
    }
}
