//! OpenVDB files: level sets and fog volumes written by OpenVDB itself (`tests/data`, see its
//! README) render the analytic sphere they were made from, in an axis-aligned frame or under
//! any affine map (rotated, sheared, flipped, with unequal voxels: those made on the spot need
//! OpenVDB's Python module), the tree stays sparse and its cell bounds are sound, broken files
//! and maps are refused with status 2 and never panic the reader, and the bunny converted by
//! OpenVDB's mesh-to-volume renders the mesh's own surface (when the data directory and
//! OpenVDB's Python module are there; skipped otherwise).

mod support;

use std::path::{Path, PathBuf};

use glam::DVec3;
use isocast::cells::CellGrid;
use isocast::csg::Class;
use isocast::field::{Source, Vdb};
use isocast::ray::Camera;
use isocast::scene::{CameraSpec, LoadLimits, Scene};
use support::{broken_files_are_refused, data_file, isocast, tmp};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
        .canonicalize()
        .expect("the test data is in the repository")
}

/// The sphere of `tests/data/sphere.vdb`: OpenVDB's createLevelSetSphere around index
/// (16, 16, 16), voxel 0.25, then translated by (−7, 2, 1.5).
const CENTRE: DVec3 = DVec3::new(-3.0, 6.0, 5.5);
const RADIUS: f64 = 2.0;
const VOXEL: f64 = 0.25;
const SIZE: u32 = 64;

fn scene_with(dir: &Path, field: &str) -> PathBuf {
    let p = dir.join("scene.toml");
    std::fs::write(&p, format!("[fields]\nv = {{ {field} }}\n")).unwrap();
    p
}

fn camera_spec() -> CameraSpec {
    CameraSpec {
        eye: CENTRE + DVec3::new(5.0, 3.5, 7.0),
        target: CENTRE + DVec3::new(0.1, -0.2, 0.0),
        up: DVec3::Y,
        fov_y: 40.0,
    }
}

/// Renders `scene` with the test camera and returns the depth image; the normals are left in
/// `n.pfm`.
fn depths(dir: &Path, scene: &Path) -> Vec<f32> {
    let s = camera_spec();
    let v = |d: DVec3| format!("{},{},{}", d.x, d.y, d.z);
    let size = SIZE.to_string();
    let o = isocast(
        &[
            "render",
            scene.to_str().unwrap(),
            "--width",
            &size,
            "--height",
            &size,
            "--eye",
            &v(s.eye),
            "--target",
            &v(s.target),
            "--depth",
            "d.pfm",
            "--normals",
            "n.pfm",
            "--out",
            "x.png",
        ],
        dir,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (w, h, _, d) = isocast::image::read_pfm(&dir.join("d.pfm")).unwrap();
    assert_eq!((w, h), (SIZE, SIZE));
    d
}

/// Whether the test camera's pixel rays hit a sphere.
fn sphere_hits(centre: DVec3, radius: f64) -> Vec<bool> {
    let cam = Camera::new(&camera_spec(), SIZE, SIZE);
    let mut out = vec![];
    for row in 0..SIZE {
        for col in 0..SIZE {
            let r = cam.ray(col, row);
            let oc = r.origin - centre;
            let b = oc.dot(r.dir);
            out.push(b * b - (oc.length_squared() - radius * radius) >= 0.0);
        }
    }
    out
}

/// For the pixels where both hit: how far (in voxels) the rendered hit point is from the
/// sphere's surface. Also the pixels where only one hits that are not next to the sphere's
/// silhouette, and the number of hits.
fn compare(ours: &[f32], centre: DVec3, radius: f64) -> (Vec<f64>, usize, usize) {
    let want = sphere_hits(centre, radius);
    let cam = Camera::new(&camera_spec(), SIZE, SIZE);
    let n = SIZE as usize;
    let (mut err, mut off_silhouette, mut hits) = (vec![], 0, 0);
    for row in 0..n {
        for col in 0..n {
            let i = row * n + col;
            match (ours[i].is_finite(), want[i]) {
                (true, true) => {
                    hits += 1;
                    let r = cam.ray(col as u32, row as u32);
                    let p = r.origin + r.dir * ours[i] as f64;
                    err.push(((p - centre).length() - radius).abs() / VOXEL);
                }
                (false, false) => {}
                _ => {
                    let mut kinds = [false; 2];
                    for dy in -1i64..=1 {
                        for dx in -1i64..=1 {
                            let (x, y) = (col as i64 + dx, row as i64 + dy);
                            if (0..n as i64).contains(&x) && (0..n as i64).contains(&y) {
                                kinds[want[y as usize * n + x as usize] as usize] = true;
                            }
                        }
                    }
                    if !(kinds[0] && kinds[1]) {
                        off_silhouette += 1;
                    }
                }
            }
        }
    }
    (err, off_silhouette, hits)
}

/// How far the normals of the spheres may be from the exact ones, in degrees.
const NORMALS_DEG: f64 = 6.0;

fn max(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}

#[test]
fn a_level_set_from_openvdb_renders_its_analytic_sphere() {
    let d = tmp("vdb-sphere");
    for (file, tol) in [("sphere.vdb", 0.05), ("sphere-half.vdb", 0.06)] {
        let scene = scene_with(&d, &format!("file = \"{}\"", data(file).display()));
        // The level set holds exact distances at the voxels; trilinear interpolation between
        // them is off by far less than a voxel on a sphere 8 voxels across.
        renders_the_sphere(&d, &scene, file, tol);
    }
}

/// Renders `scene` and checks it shows the sphere of `CENTRE` and `RADIUS`: the same pixels
/// hit (but at the silhouette), depths within `tol` voxels of 0.25, normals within
/// `NORMALS_DEG`.
fn renders_the_sphere(d: &Path, scene: &Path, what: &str, tol: f64) {
    let depth = depths(d, scene);
    let (err, off, hits) = compare(&depth, CENTRE, RADIUS);
    let normals = normal_error(d, &depth, CENTRE);
    eprintln!(
        "{what}: {hits} hits, largest error {:.3} voxels, normals within {normals:.2}°",
        max(&err)
    );
    assert!(
        hits > 400,
        "{what}: the sphere fills part of the frame: {hits}"
    );
    assert_eq!(off, 0, "{what}: hits and misses differ off the silhouette");
    assert!(max(&err) < tol, "{what}: depth error {} voxels", max(&err));
    // The gradient of the trilinear field turns at voxel faces: a few degrees on a sphere
    // 16 voxels across.
    assert!(normals < NORMALS_DEG, "{what}: normals off by {normals}°");
}

/// The frame of the scene grid of a one-field `.vdb` scene, and the index of its node 0.
fn vdb_frame(scene: &Path) -> (isocast::field::Frame, glam::IVec3) {
    let loaded = Scene::load(scene.to_str().unwrap(), &LoadLimits::default()).unwrap();
    let Source::Vdb(v) = &loaded.fields[0].source else {
        panic!("a .vdb file is a vdb source")
    };
    (loaded.grid.frame, v.offset)
}

/// Rows of the AffineMap of `tests/data/sphere-rotated.vdb` (OpenVDB's row-vector form: index
/// axis a steps by row a in the world): the voxel of `sphere.vdb` turned 30° about z, then
/// −50° about x. Its translation puts index (16, 16, 16), the sphere's centre, at `CENTRE`.
const ROTATED_AXES: [[f64; 3]; 3] = [
    [0.21650635094610968, 0.125, 0.0],
    [
        -0.0803484512108174,
        0.13916759980660487,
        -0.1915111107797445,
    ],
    [
        -0.09575555538987224,
        0.1658534870422346,
        0.16069690242163484,
    ],
];

/// The bytes of an OpenVDB file with one grid whose transform's type name `AffineMap` is
/// replaced by `name`, the grid descriptor's offsets moved to match.
fn with_map_name(good: &[u8], name: &str) -> Vec<u8> {
    let at = good
        .windows(13)
        .position(|w| w == b"\x09\0\0\0AffineMap")
        .expect("an AffineMap");
    let mut b = good[..at].to_vec();
    b.extend_from_slice(&(name.len() as u32).to_le_bytes());
    b.extend_from_slice(name.as_bytes());
    b.extend_from_slice(&good[at + 13..]);
    // The grid starts right after its descriptor, whose last fields are the grid's start,
    // block and end offsets; the last two lie past the name.
    let i64_at = |b: &[u8], p: usize| i64::from_le_bytes(b[p..p + 8].try_into().unwrap());
    let grid = (24..at)
        .find(|&q| i64_at(good, q - 24) == q as i64)
        .unwrap();
    let shift = name.len() as i64 - 9;
    for p in [grid - 16, grid - 8] {
        let v = i64_at(&b, p) + shift;
        b[p..p + 8].copy_from_slice(&v.to_le_bytes());
    }
    b
}

/// How far (in degrees) the rendered normals are from the sphere's, at most, where the ray hits.
fn normal_error(dir: &Path, depth: &[f32], centre: DVec3) -> f64 {
    let (_, _, channels, n) = isocast::image::read_pfm(&dir.join("n.pfm")).unwrap();
    assert_eq!(channels, 3);
    let cam = Camera::new(&camera_spec(), SIZE, SIZE);
    let mut worst: f64 = 0.0;
    for (i, &t) in depth.iter().enumerate().filter(|(_, t)| t.is_finite()) {
        let r = cam.ray(i as u32 % SIZE, i as u32 / SIZE);
        let want = (r.origin + r.dir * t as f64 - centre).normalize();
        let got = DVec3::new(n[3 * i] as f64, n[3 * i + 1] as f64, n[3 * i + 2] as f64);
        worst = worst.max(
            got.normalize()
                .dot(want)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees(),
        );
    }
    worst
}

#[test]
fn a_rotated_level_set_from_openvdb_renders_its_analytic_sphere() {
    let d = tmp("vdb-rotated");
    let good = std::fs::read(data("sphere-rotated.vdb")).unwrap();
    // OpenVDB writes a UnitaryMap as the affine map it holds: the same frame.
    std::fs::write(d.join("unitary.vdb"), with_map_name(&good, "UnitaryMap")).unwrap();
    for file in [data("sphere-rotated.vdb"), d.join("unitary.vdb")] {
        let scene = scene_with(&d, &format!("file = \"{}\"", file.display()));
        let (frame, offset) = vdb_frame(&scene);
        assert!(!frame.is_axis_aligned());
        // Row a of OpenVDB's matrix is column a of the column-vector one: a transposed reading
        // would turn the other way, and put the centre elsewhere.
        let m = frame.matrix();
        for (a, row) in ROTATED_AXES.iter().enumerate() {
            let col = m.col(a);
            assert!(
                (col - DVec3::from_array(*row)).length() < 1e-15,
                "axis {a}: {col}"
            );
        }
        let centre = frame.point_to_world((glam::IVec3::splat(16) - offset).as_dvec3());
        assert!((centre - CENTRE).length() < 1e-12, "{centre}");
        // The same bound as the axis-aligned sphere: the frame costs no accuracy.
        renders_the_sphere(&d, &scene, &file.display().to_string(), 0.05);
    }
}

/// Whether OpenVDB's Python module is there; if not, prints why the calling test skips.
fn has_openvdb() -> bool {
    let there = std::process::Command::new(PYTHON)
        .args(["-c", "import pyopenvdb"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !there {
        eprintln!("skipped: OpenVDB's Python module is not installed (Debian: python3-openvdb)");
    }
    there
}

const PYTHON: &str = "/usr/bin/python3";

/// Runs `scripts/make-vdb.py` with `args` in `dir` and returns its last line of output.
fn make_vdb(dir: &Path, args: &[&str]) -> String {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/make-vdb.py");
    let o = std::process::Command::new(PYTHON)
        .arg(&script)
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8(o.stdout).unwrap();
    out.lines().last().unwrap_or_default().to_string()
}

/// The world sphere made by OpenVDB's mesh-to-volume on frames that shear, rotate, flip and
/// permute unequal voxels renders where the sphere is: a reading that mixed up the axes or
/// their scales would draw an ellipsoid or move it.
#[test]
fn any_linear_frame_from_openvdb_renders_the_world_sphere() {
    if !has_openvdb() {
        return;
    }
    let d = tmp("vdb-frames");
    let centre = format!("--center={},{},{}", CENTRE.x, CENTRE.y, CENTRE.z);
    let radius = RADIUS.to_string();
    let frames: [(&str, &[&str], &str); 3] = [
        (
            "sheared",
            &[
                "--scale",
                "0.2,0.25,0.3",
                "--shear",
                "0.3,x,y",
                "--rotate",
                "x,40",
            ],
            "AffineMap",
        ),
        ("flipped", &["--scale=-0.25,0.2,-0.3"], "ScaleTranslateMap"),
        (
            "permuted",
            &[
                "--scale",
                "0.2,0.25,0.3",
                "--rotate",
                "z,90",
                "--rotate",
                "x,90",
            ],
            "AffineMap",
        ),
    ];
    for (name, frame_args, map) in frames {
        let file = format!("{name}.vdb");
        let mut args = vec![
            "ball",
            &file,
            "--radius",
            &radius,
            &centre,
            "--translate=-7,2,1.5",
        ];
        args.extend_from_slice(frame_args);
        let made: serde_json::Value = serde_json::from_str(&make_vdb(&d, &args)).unwrap();
        assert_eq!(made["map"], map, "{name}");
        let row =
            |r: usize| DVec3::from_array([0, 1, 2].map(|c| made["matrix"][r][c].as_f64().unwrap()));

        let scene = scene_with(&d, &format!("file = \"{file}\""));
        let (frame, offset) = vdb_frame(&scene);
        assert!(!frame.is_axis_aligned(), "{name}");
        // Node n is index n + offset, at row 3 + Σ index_a · row a in OpenVDB's convention.
        let node = DVec3::new(3.0, 5.0, 7.0);
        let index = node + offset.as_dvec3();
        let want = row(3) + row(0) * index.x + row(1) * index.y + row(2) * index.z;
        let got = frame.point_to_world(node);
        assert!((got - want).length() < 1e-9, "{name}: {got} vs {want}");
        // Mesh-to-volume's distances are a little rougher than createLevelSetSphere's.
        renders_the_sphere(&d, &scene, &format!("{name} ({map})"), 0.1);
    }
}

#[test]
fn a_fog_volume_renders_with_iso_and_inside_above() {
    // OpenVDB's sdfToFogVolume maps the inner half of the band linearly to 0..1 (0 on the
    // surface, 1 at 3 voxels = 0.75 deep), so its isosurface `iso` is the sphere of radius
    // 2 − 0.75·iso. Outside, the inactive values are the background 0.
    let d = tmp("vdb-fog");
    for iso in [0.25, 0.5] {
        let scene = scene_with(
            &d,
            &format!(
                "file = \"{}\", iso = {iso}, inside = \"above\"",
                data("fog.vdb").display()
            ),
        );
        let (err, off, hits) = compare(&depths(&d, &scene), CENTRE, RADIUS - iso * 3.0 * VOXEL);
        eprintln!(
            "fog iso {iso}: {hits} hits, largest error {:.3} voxels",
            max(&err)
        );
        assert!(hits > 300, "{hits}");
        assert_eq!(off, 0, "iso {iso}");
        assert!(max(&err) < 0.1, "iso {iso}: error {} voxels", max(&err));
    }
}

#[test]
fn the_tree_keeps_its_geometry_signs_and_sparse_bounds() {
    let scene = Scene::load(
        scene_with(
            &tmp("vdb-tree"),
            &format!("file = \"{}\"", data("sphere.vdb").display()),
        )
        .to_str()
        .unwrap(),
        &LoadLimits::default(),
    )
    .unwrap();
    let g = &scene.grid;
    // Active voxels span index 6..=26; two voxels of margin each side.
    assert_eq!(g.dims.to_array(), [25, 25, 25]);
    assert_eq!(g.frame.spacing, DVec3::splat(VOXEL));
    assert_eq!(g.frame.origin, DVec3::new(-6.0, 3.0, 2.5));
    let f = &scene.fields[0];
    let Source::Vdb(v) = &f.source else {
        panic!("a .vdb file is a vdb source")
    };
    assert_eq!(v.tree.background, 0.75);
    assert_eq!(v.tree.active_voxels, 4982);
    // Deep inside, the inactive values are the negated background; outside, the background.
    let centre = g.frame.point_to_grid(CENTRE).round().as_uvec3();
    assert_eq!(f.node_value(g, centre.x, centre.y, centre.z), -0.75);
    assert_eq!(f.node_value(g, 0, 0, 0), 0.75);
    // Every node value is the distance to the sphere within the band, and clamped outside it.
    for (i, j, k) in [
        (12, 12, 4),
        (4, 12, 12),
        (12, 20, 12),
        (9, 9, 9),
        (14, 10, 17),
    ] {
        let dist = (g.node_world(i, j, k) - CENTRE).length() - RADIUS;
        let val = f.node_value(g, i, j, k) as f64;
        if dist.abs() < 2.5 * VOXEL {
            assert!(
                (val - dist).abs() < 1e-3 * VOXEL,
                "{i} {j} {k}: {val} vs {dist}"
            );
        } else {
            assert_eq!(val.signum(), dist.signum());
        }
    }
    // The bound of every cell contains its node values, and settles many cells unread.
    let n = g.cells_per_axis();
    let mut settled = 0;
    for cz in 0..n.z {
        for cy in 0..n.y {
            for cx in 0..n.x {
                let lo = glam::UVec3::new(cx, cy, cz) * g.cell;
                let hi = (lo + g.cell).min(g.dims - 1);
                let (a, b) = f.bound(g, lo, hi).expect("a vdb field has a bound");
                let (min, max) = support::node_range(f, g, lo, hi);
                assert!(
                    a <= min && max <= b,
                    "cell {cx} {cy} {cz}: {a}..{b} vs {min}..{max}"
                );
                settled += (Class::of(a, b) != Class::Mixed) as u32;
            }
        }
    }
    assert!(
        settled > 0,
        "some cells are settled by their tiles and leaves"
    );
    // The stored cells are the ones the surface passes: a shell, not the whole box.
    let cells = CellGrid::build(&scene);
    assert!(cells.len() > 20 && cells.len() < (n.x * n.y * n.z) as usize);
}

#[test]
fn grids_are_chosen_by_name() {
    let d = tmp("vdb-names");
    let file = data("sphere.vdb");
    let scene = scene_with(
        &d,
        &format!("file = \"{}\", grid = \"sphere\"", file.display()),
    );
    assert!(depths(&d, &scene).iter().any(|v| v.is_finite()));
    let scene = scene_with(
        &d,
        &format!("file = \"{}\", grid = \"density\"", file.display()),
    );
    let o = isocast(&["render", scene.to_str().unwrap()], &d);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err.contains("sphere.vdb") && err.contains("\"density\"") && err.contains("\"sphere\""),
        "{err}"
    );
    // Other files have no named grids; .vdb files have no raw layout.
    for field in [
        "sphere = { center = [0, 0, 0], radius = 1 }, grid = \"a\"".to_string(),
        format!("file = \"{}\", dims = [4, 4, 4]", file.display()),
    ] {
        let scene = scene_with(&d, &field);
        let o = isocast(&["render", scene.to_str().unwrap()], &d);
        assert_eq!(o.status.code(), Some(2), "{field}");
    }
}

/// The bytes of an OpenVDB file header listing grids of the given types, without trees.
fn header_with_grids(types: &[&str]) -> Vec<u8> {
    let mut b = vec![];
    b.extend_from_slice(&0x5644_4220i64.to_le_bytes());
    b.extend_from_slice(&224u32.to_le_bytes());
    b.extend_from_slice(&10u32.to_le_bytes());
    b.extend_from_slice(&0u32.to_le_bytes());
    b.push(1);
    b.extend_from_slice(b"00000000-0000-0000-0000-000000000000");
    b.extend_from_slice(&0u32.to_le_bytes());
    b.extend_from_slice(&(types.len() as u32).to_le_bytes());
    let string = |b: &mut Vec<u8>, s: &str| {
        b.extend_from_slice(&(s.len() as u32).to_le_bytes());
        b.extend_from_slice(s.as_bytes());
    };
    for (i, t) in types.iter().enumerate() {
        string(&mut b, &format!("g{i}"));
        string(&mut b, t);
        string(&mut b, "");
        let end = (b.len() + 24) as i64;
        for _ in 0..3 {
            b.extend_from_slice(&end.to_le_bytes());
        }
    }
    b
}

#[test]
fn broken_vdb_files_exit_2_with_a_message() {
    let d = tmp("vdb-broken");
    let good = std::fs::read(data("sphere.vdb")).unwrap();
    let mut flipped = good.clone();
    flipped[8..12].copy_from_slice(&999u32.to_le_bytes());
    // A map of a kind OpenVDB does not have (the name is patched, so the layout stays).
    let mut unknown = good.clone();
    let at = good
        .windows(24)
        .position(|w| w == b"UniformScaleTranslateMap")
        .unwrap();
    unknown[at..at + 24].copy_from_slice(b"UniformScaleTranslateMaq");
    // An affine map's matrix made singular, not finite, projective; a frustum map.
    let rotated = std::fs::read(data("sphere-rotated.vdb")).unwrap();
    let matrix = rotated
        .windows(13)
        .position(|w| w == b"\x09\0\0\0AffineMap")
        .unwrap()
        + 13;
    let entry = |r: usize, c: usize| matrix + 8 * (4 * r + c);
    let patched = |r: usize, c: usize, v: f64| {
        let mut b = rotated.clone();
        b[entry(r, c)..entry(r, c) + 8].copy_from_slice(&v.to_le_bytes());
        b
    };
    let mut singular = rotated.clone();
    singular.copy_within(entry(0, 0)..entry(1, 0), entry(2, 0));
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "unknown-map.vdb",
            unknown,
            "unknown type \"UniformScaleTranslateMaq\"",
        ),
        ("singular.vdb", singular, "span no volume"),
        ("nan-map.vdb", patched(1, 1, f64::NAN), "non-finite"),
        ("projective.vdb", patched(0, 3, 0.5), "not affine"),
        (
            "frustum.vdb",
            with_map_name(&rotated, "NonlinearFrustumMap"),
            "not linear",
        ),
        ("empty.vdb", vec![], "empty"),
        (
            "garbage.vdb",
            b"P6\n1 1\n255\n\x00\x00\x00".to_vec(),
            "magic",
        ),
        (
            "truncated.vdb",
            good[..good.len() / 2].to_vec(),
            "truncated",
        ),
        ("header.vdb", good[..60].to_vec(), "truncated"),
        ("version.vdb", flipped, "version 999"),
        (
            "vectors.vdb",
            header_with_grids(&["Tree_vec3s_5_4_3", "Tree_bool_5_4_3"]),
            "no float grid",
        ),
        ("nogrids.vdb", header_with_grids(&[]), "no grids"),
    ];
    broken_files_are_refused(&d, &cases, "vdb");
    // The file is checked against the memory budget before it is read.
    std::fs::copy(data("sphere.vdb"), d.join("big.vdb")).unwrap();
    std::fs::write(d.join("big.toml"), "[fields]\nv = { file = \"big.vdb\" }\n").unwrap();
    let o = isocast(&["info", "big.toml", "--max-memory", "0"], &d);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err.contains("big.vdb") && err.contains("memory budget"),
        "{err}"
    );
}

/// Every prefix and many single-byte corruptions of real files are read without a panic:
/// either refused or read as some tree.
#[test]
fn corrupt_vdb_bytes_never_panic_the_reader() {
    let mut rng = support::Rng::new(0x5d_b0);
    for file in ["sphere.vdb", "sphere-half.vdb", "fog.vdb"] {
        let good = std::fs::read(data(file)).unwrap();
        assert!(
            Vdb::from_bytes(&good, None, 1 << 30).is_ok(),
            "{file} reads"
        );
        let step = (good.len() / 400).max(1);
        for len in (0..good.len()).step_by(step) {
            let r = std::panic::catch_unwind(|| Vdb::from_bytes(&good[..len], None, 1 << 30));
            assert!(
                matches!(r, Ok(Err(_))),
                "{file}: a prefix of {len} bytes is refused"
            );
        }
        for _ in 0..600 {
            let mut bad = good.clone();
            let at = rng.below(bad.len());
            bad[at] ^= 1 << rng.below(8);
            let r = std::panic::catch_unwind(|| Vdb::from_bytes(&bad, None, 1 << 28).map(|_| ()));
            assert!(
                r.is_ok(),
                "{file}: flipping a bit of byte {at} panics the reader"
            );
        }
    }
}

/// Leaves are decoded on all cores, yet a corrupt file is refused with the error a reading
/// leaf by leaf meets first, and a sound one gives the same tree: one thread and two agree.
#[test]
fn leaves_decoded_in_parallel_give_what_one_thread_gives() {
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let mut rng = support::Rng::new(0x1eaf);
    for file in ["sphere.vdb", "sphere-half.vdb", "fog.vdb"] {
        let good = std::fs::read(data(file)).unwrap();
        let read = |bytes: &[u8]| {
            Vdb::from_bytes(bytes, None, 1 << 28).map(|v| {
                let t = &v.tree;
                let values: Vec<u32> = (0..v.dims.x)
                    .step_by(3)
                    .map(|i| v.value(i, i % v.dims.y, i % v.dims.z).to_bits())
                    .collect();
                (v.offset, v.dims, t.active_voxels, t.leaf_count(), values)
            })
        };
        assert_eq!(one.install(|| read(&good)), two.install(|| read(&good)));
        // Flips in the leaf buffers, in the second half of the file.
        for _ in 0..200 {
            let mut bad = good.clone();
            for _ in 0..3 {
                let at = good.len() / 2 + rng.below(good.len() / 2);
                bad[at] ^= 1 << rng.below(8);
            }
            assert_eq!(
                one.install(|| read(&bad)),
                two.install(|| read(&bad)),
                "{file}"
            );
        }
    }
}

/// The bunny made into a level set by OpenVDB's mesh-to-volume (`scripts/make-vdb.py mesh`)
/// renders the mesh's own surface: depths within a voxel of the exact ray-triangle hits, and
/// the same surface as the mesh voxelised by isocast (a `mesh` field at the same resolution).
#[test]
fn the_bunny_from_openvdb_renders_the_mesh_surface_and_matches_isocasts_own() {
    let Some(off) = data_file("bunny.off") else {
        return;
    };
    if !has_openvdb() {
        return;
    }
    let d = tmp("vdb-bunny");
    make_vdb(
        &d,
        &[
            "mesh",
            off.to_str().unwrap(),
            "bunny.vdb",
            "--resolution",
            "128",
        ],
    );
    std::fs::write(
        d.join("bunny.toml"),
        "[fields]\nb = { file = \"bunny.vdb\" }\n",
    )
    .unwrap();

    let (verts, tris) = read_off(&off);
    let lo = verts.iter().copied().fold(DVec3::INFINITY, DVec3::min);
    let hi = verts.iter().copied().fold(DVec3::NEG_INFINITY, DVec3::max);
    let size = (hi - lo).max_element();
    let voxel = size / 127.0;
    let centre = (lo + hi) * 0.5;
    let spec = CameraSpec {
        eye: centre + DVec3::new(0.9, 0.7, 1.5) * size,
        target: centre,
        up: DVec3::Y,
        fov_y: 40.0,
    };
    let n = 48u32;
    let v = |d: DVec3| format!("{},{},{}", d.x, d.y, d.z);
    let size = n.to_string();
    // Renders a scene file from the test's camera, with the depth written to `depth`.
    let render = |scene: &str, depth: &str, extra: &[&str]| {
        let (eye, target) = (v(spec.eye), v(spec.target));
        let mut args = vec![
            "render", scene, "--width", &size, "--height", &size, "--eye", &eye, "--target",
            &target, "--depth", depth,
        ];
        args.extend_from_slice(extra);
        isocast(&args, &d)
    };
    let o = render("bunny.toml", "d.pfm", &["--stats"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    eprintln!("bunny.vdb: {}", String::from_utf8_lossy(&o.stdout).trim());
    let (w, _, _, depth) = isocast::image::read_pfm(&d.join("d.pfm")).unwrap();
    let w = w as usize;
    let cam = Camera::new(&spec, n, n);
    let (mut err, mut hits, mut disagree) = (vec![], 0, 0);
    for row in 0..n {
        for col in 0..n {
            let ours = depth[row as usize * w + col as usize];
            let r = cam.ray(col, row);
            let exact = tris
                .iter()
                .filter_map(|t| {
                    ray_triangle(r.origin, r.dir, verts[t[0]], verts[t[1]], verts[t[2]])
                })
                .fold(f64::INFINITY, f64::min);
            match (ours.is_finite(), exact.is_finite()) {
                (true, true) => {
                    hits += 1;
                    err.push((ours as f64 - exact).abs() / voxel);
                }
                (false, false) => {}
                _ => disagree += 1,
            }
        }
    }
    err.sort_by(f64::total_cmp);
    let median = err[err.len() / 2];
    let p95 = err[err.len() * 95 / 100];
    eprintln!(
        "bunny: {hits} hits, {disagree} hit/miss disagreements, depth error median {median:.3} p95 {p95:.3} voxels"
    );
    assert!(hits > 300, "{hits}");
    // Silhouette pixels and the thin ears may disagree; the rest must agree.
    assert!(disagree * 20 < hits, "{disagree} of {hits}");
    assert!(median < 0.1 && p95 < 0.5, "median {median}, p95 {p95}");

    // The same mesh voxelised by isocast itself, at the same resolution: the two level sets
    // show the same surface.
    std::fs::write(
        d.join("mesh.toml"),
        format!(
            "[fields]\nb = {{ mesh = {:?}, resolution = 128 }}\n",
            off.to_str().unwrap()
        ),
    )
    .unwrap();
    let o = render("mesh.toml", "m.pfm", &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (_, _, _, mesh_depth) = isocast::image::read_pfm(&d.join("m.pfm")).unwrap();
    let (mut err, mut both, mut disagree) = (vec![], 0, 0);
    for (&a, &b) in depth.iter().zip(&mesh_depth) {
        match (a.is_finite(), b.is_finite()) {
            (true, true) => {
                both += 1;
                err.push((a as f64 - b as f64).abs() / voxel);
            }
            (false, false) => {}
            _ => disagree += 1,
        }
    }
    err.sort_by(f64::total_cmp);
    let (median, p95) = (err[err.len() / 2], err[err.len() * 95 / 100]);
    eprintln!(
        "bunny.vdb against isocast's voxelised bunny: {both} common hits, {disagree} disagreements, depth difference median {median:.3} p95 {p95:.3} voxels"
    );
    assert!(disagree * 20 < both, "{disagree} of {both}");
    assert!(median < 0.1 && p95 < 0.5, "median {median}, p95 {p95}");
}

fn read_off(path: &Path) -> (Vec<DVec3>, Vec<[usize; 3]>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut words = text
        .lines()
        .map(|l| l.split('#').next().unwrap())
        .flat_map(str::split_whitespace);
    assert_eq!(words.next(), Some("OFF"));
    let mut num = || words.next().unwrap().parse::<f64>().unwrap();
    let (nv, nf, _) = (num() as usize, num() as usize, num());
    let verts = (0..nv).map(|_| DVec3::new(num(), num(), num())).collect();
    let mut tris = vec![];
    for _ in 0..nf {
        let k = num() as usize;
        let idx: Vec<usize> = (0..k).map(|_| num() as usize).collect();
        for m in 1..k - 1 {
            tris.push([idx[0], idx[m], idx[m + 1]]);
        }
    }
    (verts, tris)
}

/// Möller–Trumbore: the ray parameter of the hit with triangle (a, b, c), if any.
fn ray_triangle(o: DVec3, d: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<f64> {
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-18 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t > 0.0).then_some(t)
}

/// A tree fills a block of nodes (clamped at its far corner, as cells thinner than `cell`
/// are) with exactly the values it gives node by node: on the test sphere and, when the data
/// is there, the OpenVDB dragon, for boxes anywhere in the grid, across leaves and tiles.
#[test]
fn a_block_of_nodes_is_the_nodes_one_by_one() {
    let mut files = vec![data("sphere.vdb")];
    files.extend(data_file("dragon512.vdb"));
    let mut rng = support::Rng::new(0xb10c);
    for path in files {
        let v = Vdb::read(&path, None, 1 << 32).expect("reads");
        let dims = v.dims;
        for k in 0..2000 {
            // A few blocks of the largest cell's side, which meet more than 2³ regions.
            let side = if k < 4 {
                isocast::field::MAX_CELL as usize + 1
            } else {
                2 + rng.below(9)
            };
            let lo = glam::UVec3::new(
                rng.below(dims.x as usize) as u32,
                rng.below(dims.y as usize) as u32,
                rng.below(dims.z as usize) as u32,
            );
            // Clamped as the cell builder clamps: to the grid, or short of it.
            let hi =
                (lo + glam::UVec3::splat(rng.below(side + 1) as u32)).min(dims - glam::UVec3::ONE);
            let mut block = vec![f32::NAN; side * side * side];
            v.block(lo, hi, side, &mut block);
            let mut n = 0;
            for z in 0..side as u32 {
                for y in 0..side as u32 {
                    for x in 0..side as u32 {
                        let c = (lo + glam::UVec3::new(x, y, z)).min(hi);
                        let want = v.value(c.x, c.y, c.z);
                        assert_eq!(
                            block[n].to_bits(),
                            want.to_bits(),
                            "{}: node {c} of the block at {lo} to {hi}, side {side}",
                            path.display()
                        );
                        n += 1;
                    }
                }
            }
        }
    }
}

/// A tree's range over a box holds every value in it, and is exact on a box that is one 4³
/// octant of index space: the range is kept per octant of a leaf, not per leaf, so a cell's
/// bound is no looser than the octants it meets (on the test sphere and, when the data is
/// there, the OpenVDB dragon, for boxes anywhere, across leaves and tiles).
#[test]
fn a_range_holds_its_box_and_is_exact_on_an_octant() {
    let mut files = vec![data("sphere.vdb")];
    files.extend(data_file("dragon512.vdb"));
    let mut rng = support::Rng::new(0x0c7a);
    for path in files {
        let v = Vdb::read(&path, None, 1 << 32).expect("reads");
        let dims = v.dims.as_ivec3();
        let (mut octants, mut narrower) = (0, 0);
        for k in 0..4000 {
            let (lo, hi) = if k % 2 == 0 {
                // Any box of up to 9 nodes a side inside the grid.
                let lo = glam::IVec3::new(
                    rng.below(dims.x as usize) as i32,
                    rng.below(dims.y as usize) as i32,
                    rng.below(dims.z as usize) as i32,
                );
                let size = glam::IVec3::new(
                    rng.below(9) as i32,
                    rng.below(9) as i32,
                    rng.below(9) as i32,
                );
                (lo, (lo + size).min(dims - 1))
            } else {
                // One octant of index space (a multiple of 4 there), where it fits the grid.
                let at = glam::IVec3::new(
                    rng.below(dims.x as usize) as i32,
                    rng.below(dims.y as usize) as i32,
                    rng.below(dims.z as usize) as i32,
                );
                let lo = ((v.offset + at) & glam::IVec3::splat(!3)) - v.offset;
                let hi = lo + 3;
                if lo.min_element() < 0 || hi.cmpge(dims).any() {
                    continue;
                }
                (lo, hi)
            };
            let (a, b) = v.range(lo.as_uvec3(), hi.as_uvec3());
            let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
            for z in lo.z..=hi.z {
                for y in lo.y..=hi.y {
                    for x in lo.x..=hi.x {
                        let w = v.value(x as u32, y as u32, z as u32);
                        min = min.min(w);
                        max = max.max(w);
                    }
                }
            }
            let what = format!("{}: box {lo} to {hi}", path.display());
            assert!(
                a <= min && max <= b,
                "{what}: range {a}..{b}, values {min}..{max}"
            );
            if k % 2 == 1 {
                assert_eq!((a, b), (min, max), "{what}: one octant's range is exact");
                octants += 1;
                narrower += (a < b) as u32;
            }
        }
        assert!(octants > 1000, "{}: {octants} octants", path.display());
        assert!(
            narrower > 0,
            "{}: some octants are not constant",
            path.display()
        );
    }
}
