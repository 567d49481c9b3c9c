//! Volume files: raw and INRIMAGE-4 volumes render exactly what the same field gives as a
//! primitive, broken files are refused with status 2, and the real CT scan renders when the
//! data directory is there (`ISOCAST_DATA`, default `../shared/data`; skipped otherwise).

mod support;

use std::path::Path;

use support::{broken_files_are_refused, data_file, depth_bits, isocast, scene_is_refused, tmp};

/// The distance to a sphere of radius 9 around (12, 11, 10) on a 24 × 22 × 20 grid with
/// spacing (1, 1.25, 0.8), in f32 as the primitive path samples it.
fn sphere_samples() -> Vec<f32> {
    let mut v = vec![];
    for k in 0..20 {
        for j in 0..22 {
            for i in 0..24 {
                let p = glam::DVec3::new(i as f64, j as f64 * 1.25, k as f64 * 0.8);
                v.push(((p - glam::DVec3::new(12.0, 11.0, 10.0)).length() - 9.0) as f32);
            }
        }
    }
    v
}

fn inr_header(extra: &str) -> Vec<u8> {
    let mut h = format!(
        "#INRIMAGE-4#{{\nXDIM=24\nYDIM=22\nZDIM=20\nVDIM=1\nTYPE=float\nPIXSIZE=32 bits\nCPU=decm\nVX=1\nVY=1.25\nVZ=0.8\n{extra}"
    )
    .into_bytes();
    h.resize(252, b'\n');
    h.extend_from_slice(b"##}\n");
    h
}

const PRIMITIVE: &str = "[grid]\ndims = [24, 22, 20]\nspacing = [1, 1.25, 0.8]\n[fields]\nball = { sphere = { center = [12, 11, 10], radius = 9 } }\n";
const CAMERA: &[&str] = &[
    "--width", "40", "--height", "30", "--eye", "50,40,35", "--target", "12,11,10",
];

/// The sphere as a little-endian INR file `ball.inr` and as the primitive `prim.toml`.
fn write_ball(d: &Path) {
    let mut inr = inr_header("");
    inr.extend(sphere_samples().iter().flat_map(|v| v.to_le_bytes()));
    std::fs::write(d.join("ball.inr"), &inr).unwrap();
    std::fs::write(d.join("prim.toml"), PRIMITIVE).unwrap();
}

#[test]
fn volumes_render_what_the_primitive_renders() {
    let d = tmp("same");
    write_ball(&d);
    let be: Vec<u8> = sphere_samples()
        .iter()
        .flat_map(|v| v.to_be_bytes())
        .collect();
    std::fs::write(d.join("ball.raw"), &be).unwrap();
    std::fs::write(
        d.join("inr.toml"),
        "[fields]\nball = { file = \"ball.inr\" }\n",
    )
    .unwrap();
    std::fs::write(
        d.join("raw.toml"),
        "[fields]\nball = { file = \"ball.raw\", dims = [24, 22, 20], type = \"f32\", endian = \"big\", spacing = [1, 1.25, 0.8] }\n",
    )
    .unwrap();
    let want = depth_bits(&d, "prim.toml", CAMERA);
    assert!(
        want.iter().any(|&b| f32::from_bits(b).is_finite()),
        "the sphere is seen"
    );
    assert_eq!(depth_bits(&d, "inr.toml", CAMERA), want, "INR volume");
    assert_eq!(
        depth_bits(&d, "raw.toml", CAMERA),
        want,
        "big-endian raw volume"
    );
    // `inside = "above"` with iso flips the field: the complement seen from outside is the box
    // with a spherical hole, so the first hits move to the grid box's faces.
    std::fs::write(
        d.join("flip.toml"),
        "[fields]\nball = { file = \"ball.inr\", inside = \"above\" }\n",
    )
    .unwrap();
    assert_ne!(depth_bits(&d, "flip.toml", CAMERA), want);
}

#[test]
fn broken_volume_files_exit_2_with_a_message() {
    let d = tmp("broken");
    let body: Vec<u8> = sphere_samples()
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let mut truncated = inr_header("");
    truncated.extend_from_slice(&body[..body.len() - 7]);
    let mut vdim = String::from_utf8(inr_header(""))
        .unwrap()
        .replace("VDIM=1", "VDIM=3")
        .into_bytes();
    vdim.extend_from_slice(&body);
    let mut nan = inr_header("");
    let mut bad = body.clone();
    bad[400..404].copy_from_slice(&f32::NAN.to_le_bytes());
    nan.extend_from_slice(&bad);
    let mut no_end = b"#INRIMAGE-4#{\nXDIM=2\n".to_vec();
    no_end.resize(70_000, b'\n');
    let huge = {
        let mut h =
            b"#INRIMAGE-4#{\nXDIM=65536\nYDIM=65536\nZDIM=65536\nTYPE=float\nPIXSIZE=32 bits\n"
                .to_vec();
        h.resize(252, b'\n');
        h.extend_from_slice(b"##}\n");
        h
    };
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("truncated.inr", truncated, "bytes"),
        ("vdim.inr", vdim, "VDIM"),
        ("nan.inr", nan, "finite"),
        ("noend.inr", no_end, "##}"),
        ("huge.inr", huge, "memory"),
        ("empty.inr", vec![], "INRIMAGE"),
        (
            "garbage.inr",
            b"P6\n1 1\n255\n\x00\x00\x00".to_vec(),
            "INRIMAGE",
        ),
    ];
    broken_files_are_refused(&d, &cases, "inr");
}

#[test]
fn the_skull_ct_scan_renders() {
    let Some(skull) = data_file("skull.inr") else {
        return;
    };
    let d = tmp("skull");
    std::fs::write(
        d.join("skull.toml"),
        format!(
            "[fields]\nscan = {{ file = \"{}\", iso = 2.9, inside = \"above\" }}\n",
            skull.display()
        ),
    )
    .unwrap();
    let o = isocast(
        &[
            "render",
            "skull.toml",
            "--width",
            "64",
            "--height",
            "64",
            "--stats",
            "--out",
            "s.png",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8(o.stdout).unwrap().trim()).unwrap();
    assert_eq!(v["fields"], 1);
    let hits = v["hits"].as_u64().unwrap();
    assert!(
        hits > 400 && hits < 64 * 64,
        "the skull fills part of the frame: {hits} hits"
    );
    // The bone surface is a shell: far fewer cells than the 16³ in the grid.
    assert!(v["cells"].as_u64().unwrap() < 2000);
}

/// A file keeps its own geometry: `[grid]` may add `cell` and restate dims, not contradict it.
#[test]
fn a_file_keeps_its_geometry_under_a_grid_table() {
    let d = tmp("geometry");
    write_ball(&d);
    std::fs::write(
        d.join("cell.toml"),
        "[grid]\ndims = [24, 22, 20]\ncell = 4\n[fields]\nball = { file = \"ball.inr\" }\n",
    )
    .unwrap();
    assert_eq!(
        depth_bits(&d, "cell.toml", CAMERA),
        depth_bits(&d, "prim.toml", CAMERA)
    );
    let text =
        "[grid]\ndims = [24, 22, 20]\nspacing = 2\n[fields]\nball = { file = \"ball.inr\" }\n";
    scene_is_refused(&d, "render", "clash.toml", text, "spacing");
}

/// Hostile inputs to the scene parser and the raw and INR readers: each exits 2 quickly with
/// one line naming the file, never a panic, a hang or an allocation sized by the header.
#[test]
fn hostile_inputs_exit_2_quickly() {
    let d = tmp("hostile");
    let inr = |dims: &str, ty: &str| {
        let mut h = format!("#INRIMAGE-4#{{\n{dims}\nVDIM=1\n{ty}\n").into_bytes();
        h.resize(252, b'\n');
        h.extend_from_slice(b"##}\n");
        h
    };
    let files: Vec<(&str, Vec<u8>)> = vec![
        // 2^63 u8 samples: the byte count fits in 64 bits, its f32 size does not.
        (
            "wide.inr",
            inr(
                "XDIM=2147483648\nYDIM=2147483648\nZDIM=2",
                "TYPE=unsigned fixed\nPIXSIZE=8 bits",
            ),
        ),
        (
            "overflow.inr",
            inr(
                "XDIM=4294967295\nYDIM=4294967295\nZDIM=4294967295",
                "TYPE=float\nPIXSIZE=32 bits",
            ),
        ),
        (
            "long.inr",
            [
                inr(
                    "XDIM=100000\nYDIM=2\nZDIM=2",
                    "TYPE=unsigned fixed\nPIXSIZE=8 bits",
                ),
                vec![0; 400_000],
            ]
            .concat(),
        ),
        ("truncated.inr", b"#INRIMAGE-4#{\nXDIM=4\n".to_vec()),
        ("empty.raw", vec![]),
    ];
    for (name, bytes) in &files {
        std::fs::write(d.join(name), bytes).unwrap();
    }
    let scenes: Vec<(&str, String, &str)> = vec![
        ("wide", "[fields]\nv = { file = \"wide.inr\" }\n".into(), "65536"),
        ("overflow", "[fields]\nv = { file = \"overflow.inr\" }\n".into(), "65536"),
        ("long", "[fields]\nv = { file = \"long.inr\" }\n".into(), "65536"),
        ("truncated", "[fields]\nv = { file = \"truncated.inr\" }\n".into(), "##}"),
        (
            "empty-raw",
            "[fields]\nv = { file = \"empty.raw\", dims = [2, 2, 2], type = \"u8\" }\n".into(),
            "bytes",
        ),
        (
            "raw-budget",
            "[fields]\nv = { file = \"empty.raw\", dims = [65536, 65536, 65536], type = \"f32\" }\n"
                .into(),
            "memory",
        ),
        (
            "raw-offset",
            "[fields]\nv = { file = \"empty.raw\", dims = [2, 2, 2], type = \"u8\", offset = 9223372036854775807 }\n"
                .into(),
            "bytes",
        ),
        (
            "raw-dir",
            "[fields]\nv = { file = \".\", dims = [2, 2, 2], type = \"u8\" }\n".into(),
            "directory",
        ),
        (
            "grid",
            "[grid]\ndims = [65536, 65536, 65536]\n[fields]\nb = { sphere = { center = [1, 1, 1], radius = 5 } }\n"
                .into(),
            "cells",
        ),
        ("empty", String::new(), "[fields]"),
        ("cut", "[grid]\ndims = [64, 64".into(), "unclosed"),
        (
            "deep",
            format!(
                "csg = \"{}a{}\"\n[grid]\ndims = [8, 8, 8]\n[fields]\na = {{ sphere = {{ center = [1, 1, 1], radius = 5 }} }}\n",
                "(".repeat(100_000),
                ")".repeat(100_000)
            ),
            "deeper",
        ),
        ("nested", format!("x = {}{}\n", "[".repeat(100_000), "]".repeat(100_000)), "recurs"),
    ];
    for (name, text, word) in &scenes {
        let scene = format!("{name}.toml");
        std::fs::write(d.join(&scene), text).unwrap();
        let start = std::time::Instant::now();
        let o = isocast(&["info", &scene], &d);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(&scene) && err.contains(word),
            "{name}: the message names the file and says '{word}': {err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "{name}: one line: {err}");
        assert!(start.elapsed().as_secs() < 5, "{name} is refused quickly");
    }
    // Text that is not UTF-8, and a folder where the scene should be.
    std::fs::write(d.join("binary.toml"), b"\xff\xfe[fields]").unwrap();
    std::fs::create_dir_all(d.join("folder.toml")).unwrap();
    for scene in ["binary.toml", "folder.toml"] {
        let o = isocast(&["info", scene], &d);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{scene}: {err}");
        assert!(err.contains(scene), "{err}");
    }
}

/// A named pipe where a volume should be is refused before it is opened (opening one blocks
/// until something writes to it).
#[cfg(unix)]
#[test]
fn a_pipe_is_not_a_volume_file() {
    let d = tmp("fifo");
    let made = std::process::Command::new("mkfifo")
        .arg(d.join("pipe.inr"))
        .status();
    if !made.is_ok_and(|s| s.success()) {
        eprintln!("skipped: mkfifo is not available");
        return;
    }
    std::fs::write(d.join("p.toml"), "[fields]\nv = { file = \"pipe.inr\" }\n").unwrap();
    let start = std::time::Instant::now();
    let o = isocast(&["info", "p.toml"], &d);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("regular file"), "{err}");
    assert!(start.elapsed().as_secs() < 5);
}
