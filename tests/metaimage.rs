//! MetaImage volumes: the writer and reader round-trip exactly; every supported layout (`.mha`
//! and `.mhd`, raw, zlib and gzip, either byte order, `HeaderSize`, ITK's extra keys, the key
//! aliases, a flipped and permuted `TransformMatrix`, 4D with a last axis of 1) renders what
//! the same field gives as a primitive; every element type decodes; broken files exit 2 with a
//! message naming the file.

mod support;

use std::io::Write;

use glam::DVec3;
use isocast::field::metaimage::{read_metaimage, write_metaimage};
use support::ball::{
    DIMS, assert_same_volume, be_f64, each_renders, every_integer_type_reads_back, gzip, le_f32,
    primitive_depth, sphere, turned,
};
use support::{broken_files_are_refused, isocast, one_field_scene, scene_is_refused, tmp};

fn zlib(bytes: &[u8]) -> Vec<u8> {
    let mut z = flate2::write::ZlibEncoder::new(vec![], flate2::Compression::fast());
    z.write_all(bytes).unwrap();
    z.finish().unwrap()
}

/// `header` followed by `data`.
fn local(header: &str, data: &[u8]) -> Vec<u8> {
    [header.as_bytes(), data].concat()
}

#[test]
fn write_then_read_gives_the_volume_back() {
    let d = tmp("mha-roundtrip");
    let vol = sphere();
    for (name, compressed) in [
        ("raw.mha", false),
        ("z.mha", true),
        ("raw.mhd", false),
        ("z.mhd", true),
    ] {
        let path = d.join(name);
        write_metaimage(&path, &vol, compressed).unwrap();
        assert_same_volume(&read_metaimage(&path, 1 << 30).unwrap(), &vol, name);
    }
    let len = |f: &str| std::fs::metadata(d.join(f)).unwrap().len();
    assert!(len("raw.raw") == 4 * vol.data.len() as u64 && len("z.zraw") < len("raw.raw"));
    assert!(len("z.mha") < len("raw.mha"));
    // A volume whose samples do not match its dims is not written, nor a file of another kind.
    let mut short = vol.clone();
    short.data.pop();
    assert!(write_metaimage(&d.join("short.mha"), &short, false).is_err());
    assert!(write_metaimage(&d.join("ball.nrrd"), &vol, false).is_err());
}

/// Every layout of the same samples renders what the primitive renders, bit for bit.
#[test]
fn every_layout_renders_what_the_primitive_renders() {
    let d = tmp("mha-layouts");
    let vol = sphere();
    let want = primitive_depth(&d);

    write_metaimage(&d.join("written.mha"), &vol, false).unwrap();
    write_metaimage(&d.join("written-z.mha"), &vol, true).unwrap();
    write_metaimage(&d.join("written.mhd"), &vol, false).unwrap();
    write_metaimage(&d.join("written-z.mhd"), &vol, true).unwrap();

    let geometry = "ElementSpacing = 1 1.25 0.8\nOffset = 5 -2 1\n";
    let head = |fields: &str, file: &str| {
        format!(
            "ObjectType = Image\nNDims = 3\nDimSize = 24 22 20\nElementType = MET_FLOAT\n{geometry}{fields}ElementDataFile = {file}\n"
        )
    };
    let le = le_f32(&vol.data);
    let mut files: Vec<(&str, Vec<u8>)> = vec![];

    // As ITK writes a header, with CRLF line ends and the keys the reader passes over; the
    // samples as big-endian doubles, the geometry under the keys' other names.
    let be_f64 = be_f64(&vol.data);
    let itk = "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = True\nElementByteOrderMSB = True\nCompressedData = False\nComment = by hand\nRotation = 1 0 0 0 1 0 0 0 1\nPosition = 5 -2 1\nOrigin = 5.0 -2.0 1.0\nCenterOfRotation = 0 0 0\nAnatomicalOrientation = RAI\nElementSize = 1 1.25 0.8\nDimSize = 24 22 20\nModality = MET_MOD_CT\nITK_InputFilterName = MetaImageIO\nElementNumberOfChannels = 1\nElementType = MET_DOUBLE\nElementDataFile = LOCAL\n";
    files.push(("itk-crlf.mha", local(&itk.replace('\n', "\r\n"), &be_f64)));

    // Compressed in one stream, as zlib in the same file and as gzip in a data file (MetaIO
    // takes either), with and without CompressedDataSize.
    let z = zlib(&le);
    files.push((
        "zlib.mha",
        local(
            &head(
                &format!("CompressedData = True\nCompressedDataSize = {}\n", z.len()),
                "LOCAL",
            ),
            &z,
        ),
    ));
    std::fs::create_dir_all(d.join("data")).unwrap();
    std::fs::write(d.join("data/ball.gz"), gzip(&le)).unwrap();
    files.push((
        "gzip.mhd",
        head("CompressedData = True\n", "data/ball.gz").into_bytes(),
    ));

    // HeaderSize -1: the data is the last bytes of the file, whatever precedes them.
    std::fs::write(
        d.join("at-end.raw"),
        [&b"some other tool's header\n\x00\x01"[..], &le].concat(),
    )
    .unwrap();
    files.push((
        "at-end.mhd",
        head("HeaderSize = -1\n", "at-end.raw").into_bytes(),
    ));
    files.push((
        "at-end.mha",
        local(
            &head("HeaderSize = -1\n", "LOCAL"),
            &[&b"junk"[..], &le].concat(),
        ),
    ));

    // HeaderSize n: the data starts at byte n of the data file, the header's own file for
    // LOCAL data.
    std::fs::write(d.join("skip.raw"), [&b"1234567"[..], &le].concat()).unwrap();
    files.push((
        "skip.mhd",
        head("HeaderSize = 7\n", "skip.raw").into_bytes(),
    ));
    let mut skip = 0;
    let header = loop {
        let h = head(&format!("HeaderSize = {skip}\n"), "LOCAL");
        if h.len() + 5 == skip {
            break h;
        }
        skip = h.len() + 5;
    };
    files.push(("skip.mha", local(&header, &[&b"pad!\n"[..], &le].concat())));

    // 4D with a last axis of size 1, as ITK writes a 3D image in a 4D pipeline.
    files.push((
        "4d.mha",
        local(
            "NDims = 4\nDimSize = 24 22 20 1\nElementSpacing = 1 1.25 0.8 1\nOffset = 5 -2 1 0\nTransformMatrix = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n",
            &le,
        ),
    ));

    // The frame LPS-style writers use: the first index axis runs along −y, the second along
    // +x (each three numbers of TransformMatrix are one index axis's direction). Reordered
    // on load, every node lands where it was, so the picture is the same.
    let (nx, ny, nz) = (DIMS[0], DIMS[1], DIMS[2]);
    files.push((
        "flipped-permuted.mha",
        local(
            &format!(
                "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\nCompressedData = False\nTransformMatrix = 0 -1 0 1 0 0 0 0 1\nOffset = 5 {} 1\nAnatomicalOrientation = ???\nElementSpacing = 1.25 1 0.8\nDimSize = {ny} {nx} {nz}\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n",
                -2.0 + 1.25 * (ny - 1) as f64
            ),
            &le_f32(&turned(&vol)),
        ),
    ));

    let written = [
        "written.mha",
        "written-z.mha",
        "written.mhd",
        "written-z.mhd",
    ];
    each_renders(&d, &written, &files, &want);
}

/// Each element type decodes to its value, in either byte order.
#[test]
fn every_sample_type_decodes() {
    let d = tmp("mha-types");
    let types = [
        ("MET_UCHAR", 1, false),
        ("MET_CHAR", 1, true),
        ("MET_USHORT", 2, false),
        ("MET_SHORT", 2, true),
        ("MET_UINT", 4, false),
        ("MET_INT", 4, true),
        ("MET_ULONG", 4, false),
        ("MET_LONG", 4, true),
        ("MET_ULONG_LONG", 8, false),
        ("MET_LONG_LONG", 8, true),
    ];
    every_integer_type_reads_back(&types, |ty, big, samples| {
        let header = format!(
            "NDims = 3\nDimSize = 2 2 2\nBinaryDataByteOrderMSB = {}\nElementType = {ty}\nElementDataFile = LOCAL\n",
            if big { "True" } else { "False" }
        );
        let path = d.join("t.mha");
        std::fs::write(&path, local(&header, &samples)).unwrap();
        read_metaimage(&path, 1 << 20).unwrap()
    });
    let floats = [-1.5f64, 0.0, 0.25, 2.0, 3.0, 1e6, -7.0, 8.5];
    for (ty, bytes) in [
        (
            "MET_FLOAT",
            floats
                .iter()
                .flat_map(|&x| (x as f32).to_be_bytes())
                .collect::<Vec<u8>>(),
        ),
        (
            "MET_DOUBLE",
            floats.iter().flat_map(|&x| x.to_be_bytes()).collect(),
        ),
    ] {
        let header = format!(
            "NDims = 3\nDimSize = 2 2 2\nElementByteOrderMSB = True\nElementSpacing = 0.5 2 3\nElementType = {ty}\nElementDataFile = LOCAL\n"
        );
        std::fs::write(d.join("f.mha"), local(&header, &bytes)).unwrap();
        let vol = read_metaimage(&d.join("f.mha"), 1 << 20).unwrap();
        let want: Vec<f32> = floats.iter().map(|&x| x as f32).collect();
        assert_eq!(vol.data, want, "{ty}");
        assert_eq!(vol.frame.spacing, DVec3::new(0.5, 2.0, 3.0));
    }
}

fn header(fields: &str) -> String {
    format!("ObjectType = Image\nNDims = 3\nElementType = MET_FLOAT\n{fields}")
}

/// A 2×2×2 float header with `fields`, its data in the same file.
fn attached(fields: &str, data: &[u8]) -> Vec<u8> {
    local(
        &header(&format!(
            "DimSize = 2 2 2\n{fields}ElementDataFile = LOCAL\n"
        )),
        data,
    )
}

#[test]
fn broken_metaimage_files_exit_2_naming_the_file() {
    let d = tmp("mha-broken");
    let good = le_f32(&[1.0f32; 8]);
    let z = "CompressedData = True\n";
    let mut nan = good.clone();
    nan[12..16].copy_from_slice(&f32::NAN.to_le_bytes());
    let mut inf = good.clone();
    inf[0..4].copy_from_slice(&f32::INFINITY.to_le_bytes());
    let stream = zlib(&good);
    let mut bad_sum = stream.clone();
    let at = bad_sum.len() - 1;
    bad_sum[at] ^= 0xff;
    // 8 MiB of zeros in a few KiB, for a 2×2×2 image that needs 32 bytes.
    let bomb = {
        let mut e = flate2::write::ZlibEncoder::new(vec![], flate2::Compression::best());
        e.write_all(&vec![0u8; 8 << 20]).unwrap();
        e.finish().unwrap()
    };
    std::fs::create_dir_all(d.join("folder")).unwrap();
    let detached = |fields: &str, file: &str| {
        header(&format!(
            "DimSize = 2 2 2\n{fields}ElementDataFile = {file}\n"
        ))
        .into_bytes()
    };
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty.mha", vec![], "empty"),
        ("notmeta.mha", b"P5\n2 2\n255\n".to_vec(), "not a MetaImage"),
        ("binary.mha", vec![0xff, 0xfe, 0x00, b'\n'], "not text"),
        ("truncated.mha", attached("", &good[..27]), "truncated"),
        (
            "long.mha",
            attached("", &[&good[..], b"xx"].concat()),
            "exactly",
        ),
        (
            "noend.mha",
            header("DimSize = 2 2 2\n").into_bytes(),
            "ElementDataFile",
        ),
        (
            "nodims.mha",
            local(&header("ElementDataFile = LOCAL\n"), &good),
            "DimSize",
        ),
        (
            "notype.mha",
            local(
                "NDims = 3\nDimSize = 2 2 2\nElementDataFile = LOCAL\n",
                &good,
            ),
            "ElementType",
        ),
        (
            "type.mha",
            local(
                "NDims = 3\nDimSize = 2 2 2\nElementType = MET_STRING\nElementDataFile = LOCAL\n",
                &good,
            ),
            "MET_STRING' is not read",
        ),
        (
            "ascii.mha",
            attached("BinaryData = False\n", b"1 1 1 1 1 1 1 1\n"),
            "ASCII",
        ),
        (
            "bool.mha",
            attached("CompressedData = maybe\n", &good),
            "True or False",
        ),
        (
            "ndims2.mha",
            local(
                "NDims = 2\nDimSize = 4 2\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n",
                &good,
            ),
            "only 3D",
        ),
        (
            "4d.mha",
            local(
                "NDims = 4\nDimSize = 2 2 1 2\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n",
                &good,
            ),
            "last axis",
        ),
        (
            "dimcount.mha",
            local(&header("DimSize = 2 2\nElementDataFile = LOCAL\n"), &good),
            "2 numbers",
        ),
        (
            "objecttype.mha",
            attached("ObjectType = Tube\n", &good),
            "twice",
        ),
        (
            "tube.mha",
            local(
                "ObjectType = Tube\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n",
                &good,
            ),
            "only images",
        ),
        (
            "channels.mha",
            attached("ElementNumberOfChannels = 3\n", &good),
            "one channel",
        ),
        (
            "dims0.mha",
            local(&header("DimSize = 2 0 2\nElementDataFile = LOCAL\n"), &good),
            "positive",
        ),
        (
            "overflow.mha",
            local(
                &header("DimSize = 4294967296 4294967296 4294967296\nElementDataFile = LOCAL\n"),
                &good,
            ),
            "65536",
        ),
        (
            "huge.mha",
            local(
                &header("DimSize = 65536 65536 65536\nElementDataFile = LOCAL\n"),
                &good,
            ),
            "memory",
        ),
        (
            "spacing0.mha",
            attached("ElementSpacing = 1 0 1\n", &good),
            "spacing",
        ),
        (
            "spacingnan.mha",
            attached("ElementSpacing = nan 1 1\n", &good),
            "finite numbers",
        ),
        (
            "same-axis.mha",
            attached("TransformMatrix = -1 0 0 1 0 0 0 0 1\n", &good),
            "span no volume",
        ),
        (
            "matrix8.mha",
            attached("TransformMatrix = 1 0 0 0 1 0 0 0\n", &good),
            "NDims needs 9",
        ),
        (
            "aliases.mha",
            attached("Offset = 0 0 0\nOrigin = 1 1 1\n", &good),
            "differs from Offset",
        ),
        (
            "byteorder.mha",
            attached(
                "BinaryDataByteOrderMSB = True\nElementByteOrderMSB = False\n",
                &good,
            ),
            "disagrees",
        ),
        ("nan.mha", attached("", &nan), "finite"),
        ("inf.mha", attached("", &inf), "finite"),
        (
            "ztrunc.mha",
            attached(z, &stream[..stream.len() / 2]),
            "truncated",
        ),
        (
            "zcorrupt.mha",
            attached(z, b"this is not zlib at all"),
            "zlib",
        ),
        ("zsum.mha", attached(z, &bad_sum), "zlib"),
        ("bomb.mha", attached(z, &bomb), "more than"),
        (
            "zsize.mha",
            attached(&format!("{z}CompressedDataSize = 100000\n"), &stream),
            "CompressedDataSize",
        ),
        (
            "zatend.mha",
            attached(&format!("{z}HeaderSize = -1\n"), &stream),
            "uncompressed",
        ),
        (
            "headersize.mha",
            attached("HeaderSize = 5\n", &good),
            "within the header",
        ),
        (
            "headersize-2.mha",
            attached("HeaderSize = -2\n", &good),
            "HeaderSize",
        ),
        (
            "atend-short.mha",
            attached("HeaderSize = -1\n", &good[..20]),
            "truncated",
        ),
        ("nodata.mhd", detached("", "missing.raw"), "missing.raw"),
        ("dirdata.mhd", detached("", "folder"), "directory"),
        ("list.mhd", detached("", "LIST\na.raw\nb.raw"), "LIST"),
        (
            "pattern.mhd",
            detached("", "slice%03d.raw 1 2 1"),
            "patterns",
        ),
        ("nofile.mhd", detached("", ""), "names no file"),
    ];
    broken_files_are_refused(&d, &cases, "mha");
    std::fs::create_dir_all(d.join("dir.mhd")).unwrap();
    let text = "[fields]\nv = { file = \"dir.mhd\" }\n";
    scene_is_refused(&d, "render", "dirmhd.toml", text, "directory");

    // A file within the budget is refused when --max-memory says it is not.
    write_metaimage(&d.join("ball.mha"), &sphere(), true).unwrap();
    let scene = one_field_scene(&d, "file", "ball.mha");
    let o = isocast(&["info", &scene, "--max-memory", "0"], &d);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("memory budget"));
    // Layout keys belong to raw files only.
    let text = "[fields]\nv = { file = \"ball.mha\", type = \"u8\" }\n";
    scene_is_refused(&d, "info", "keys.toml", text, "fields.v.type");
}

/// An oblique `TransformMatrix` (each run of three numbers one index axis's direction, as ITK
/// reads it) is kept: every node sits at `Offset + Σ spacing·direction·index`, and the samples
/// stay as they are.
#[test]
fn an_oblique_transform_matrix_is_kept() {
    let d = tmp("mha-oblique");
    let data: Vec<f32> = (0..8).map(|v| v as f32).collect();
    let f = attached(
        "ElementSpacing = 1 2 0.5\nOffset = 3 -1 2\nTransformMatrix = 0.6 0.8 0 -0.8 0.6 0 0 0 1\n",
        &le_f32(&data),
    );
    std::fs::write(d.join("oblique.mha"), f).unwrap();
    let vol = read_metaimage(&d.join("oblique.mha"), 1 << 30).unwrap();
    assert!(!vol.frame.is_axis_aligned());
    assert_eq!(vol.data, data);
    let node = DVec3::new(1.0, 1.0, 1.0);
    let want = DVec3::new(3.0, -1.0, 2.0)
        + DVec3::new(0.6, 0.8, 0.0)
        + DVec3::new(-0.8, 0.6, 0.0) * 2.0
        + DVec3::new(0.0, 0.0, 1.0) * 0.5;
    let got = vol.frame.point_to_world(node);
    assert!((got - want).length() < 1e-12, "{got} vs {want}");
}
