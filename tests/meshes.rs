//! Mesh fields: an icosphere and a cube written by the tests in every format give the exact
//! sphere and box distances at the band nodes and the right sign everywhere, a cube with a hole
//! keeps its inside, broken files are refused with status 2 and the file's name, `voxelize`
//! writes what the field holds, and the real bunny and dragon render when the data directory
//! is there (`ISOCAST_DATA`, default `../shared/data`; skipped otherwise).

mod support;

use std::io::Write;
use std::path::{Path, PathBuf};

use glam::{DVec3, UVec3};
use isocast::field::{Field, Source};
use isocast::scene::{LoadLimits, Scene};
use support::{data_file, isocast, one_field_scene, scene_is_refused, tmp};

const CENTRE: DVec3 = DVec3::new(1.0, -2.0, 3.0);
const RADIUS: f64 = 10.0;

/// An icosphere: the icosahedron subdivided `level` times, projected onto the sphere,
/// counter-clockwise seen from outside.
fn icosphere(level: u32) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<DVec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|p| DVec3::from_array(*p).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut mid = std::collections::HashMap::new();
        let mut next = vec![];
        for tri in &f {
            let mut m = [0u32; 3];
            for e in 0..3 {
                let (a, b) = (tri[e], tri[(e + 1) % 3]);
                m[e] = *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
                    v.len() as u32 - 1
                });
            }
            next.push([tri[0], m[0], m[2]]);
            next.push([tri[1], m[1], m[0]]);
            next.push([tri[2], m[2], m[1]]);
            next.push(m);
        }
        f = next;
    }
    (v.into_iter().map(|p| CENTRE + p * RADIUS).collect(), f)
}

/// The closed cube `[lo, hi]`, each face cut into `n` × `n` quads of two triangles, outward;
/// `hole` leaves out that many quads in the middle of the +z face.
fn cube(lo: DVec3, hi: DVec3, n: u32, hole: u32) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let mut v = vec![];
    let mut f = vec![];
    // Each face: a corner and two edge directions whose cross product points outward.
    let size = hi - lo;
    let faces = [
        (lo, DVec3::Y * size.y, DVec3::X * size.x),
        (
            DVec3::new(lo.x, lo.y, hi.z),
            DVec3::X * size.x,
            DVec3::Y * size.y,
        ),
        (lo, DVec3::X * size.x, DVec3::Z * size.z),
        (
            DVec3::new(lo.x, hi.y, lo.z),
            DVec3::Z * size.z,
            DVec3::X * size.x,
        ),
        (lo, DVec3::Z * size.z, DVec3::Y * size.y),
        (
            DVec3::new(hi.x, lo.y, lo.z),
            DVec3::Y * size.y,
            DVec3::Z * size.z,
        ),
    ];
    for (face, &(o, du, dv)) in faces.iter().enumerate() {
        let base = v.len() as u32;
        for j in 0..=n {
            for i in 0..=n {
                v.push(o + du * (i as f64 / n as f64) + dv * (j as f64 / n as f64));
            }
        }
        for j in 0..n {
            for i in 0..n {
                let middle = n / 2;
                if face == 1 && j == middle && (middle..middle + hole).contains(&i) {
                    continue;
                }
                let q = |a: u32, b: u32| base + a + (n + 1) * b;
                f.push([q(i, j), q(i + 1, j), q(i + 1, j + 1)]);
                f.push([q(i, j), q(i + 1, j + 1), q(i, j + 1)]);
            }
        }
    }
    (v, f)
}

fn box_distance(p: DVec3, lo: DVec3, hi: DVec3) -> f64 {
    let c = (lo + hi) * 0.5;
    let h = (hi - lo) * 0.5;
    let q = (p - c).abs() - h;
    q.max(DVec3::ZERO).length() + q.max_element().min(0.0)
}

fn write_off(path: &Path, v: &[DVec3], f: &[[u32; 3]]) {
    let mut s = format!("OFF\n# a comment\n{} {} 0\n", v.len(), f.len());
    for p in v {
        s += &format!("{} {} {}\n", p.x, p.y, p.z);
    }
    for t in f {
        s += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    std::fs::write(path, s).unwrap();
}

/// The icosphere of `level` written to `s.off` in `dir`.
fn icosphere_off(dir: &Path, level: u32) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let (v, f) = icosphere(level);
    write_off(&dir.join("s.off"), &v, &f);
    (v, f)
}

fn ply_header(format: &str, v: usize, f: usize) -> String {
    format!(
        "ply\nformat {format} 1.0\ncomment a test\nelement vertex {v}\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nelement face {f}\nproperty list uchar int vertex_indices\nend_header\n"
    )
}

fn ply_ascii(v: &[DVec3], f: &[[u32; 3]]) -> Vec<u8> {
    let mut s = ply_header("ascii", v.len(), f.len());
    for p in v {
        s += &format!("{} {} {} 7\n", p.x, p.y, p.z);
    }
    for t in f {
        s += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    s.into_bytes()
}

/// Binary PLY, little-endian or, with `big_endian`, big-endian.
fn ply_binary(v: &[DVec3], f: &[[u32; 3]], big_endian: bool) -> Vec<u8> {
    let format = if big_endian {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut b = ply_header(format, v.len(), f.len()).into_bytes();
    // Each value's little-endian bytes, reversed in a big-endian file.
    let mut put = |le: &[u8]| {
        let at = b.len();
        b.extend_from_slice(le);
        if big_endian {
            b[at..].reverse();
        }
    };
    for p in v {
        for c in p.to_array() {
            put(&c.to_le_bytes());
        }
        put(&[7]);
    }
    for t in f {
        put(&[3]);
        for i in t {
            put(&(*i as i32).to_le_bytes());
        }
    }
    b
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut z = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    z.write_all(bytes).unwrap();
    z.finish().unwrap()
}

/// OBJ with 1-based indices; `quads` joins each pair of triangles `[a, b, c]`, `[a, c, d]`
/// (as `cube` makes them) into the quad `a b c d`, so the fan triangulation is exercised.
fn obj(v: &[DVec3], f: &[[u32; 3]], quads: bool) -> String {
    let mut s = String::from("# a test\no thing\n");
    for p in v {
        s += &format!("v {} {} {}\n", p.x, p.y, p.z);
    }
    if quads {
        for q in f.chunks_exact(2) {
            assert_eq!(
                (q[0][0], q[0][2]),
                (q[1][0], q[1][1]),
                "a quad's two halves"
            );
            let [a, b, c] = q[0];
            let d = q[1][2];
            s += &format!("f {} {} {} {}\n", a + 1, b + 1, c + 1, d + 1);
        }
    } else {
        for t in f {
            s += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
        }
    }
    s
}

fn stl_ascii(v: &[DVec3], f: &[[u32; 3]]) -> String {
    let mut s = String::from("solid test\n");
    for t in f {
        s += "  facet normal 0 0 0\n    outer loop\n";
        for &i in t {
            let p = v[i as usize];
            s += &format!("      vertex {} {} {}\n", p.x, p.y, p.z);
        }
        s += "    endloop\n  endfacet\n";
    }
    s + "endsolid test\n"
}

fn stl_binary(v: &[DVec3], f: &[[u32; 3]]) -> Vec<u8> {
    // A header that starts with "solid", as many exporters write: the length decides.
    let mut b = b"solid but binary".to_vec();
    b.resize(80, b' ');
    b.extend_from_slice(&(f.len() as u32).to_le_bytes());
    for t in f {
        b.extend_from_slice(&[0u8; 12]);
        for &i in t {
            for c in v[i as usize].to_array() {
                b.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        b.extend_from_slice(&[0u8; 2]);
    }
    b
}

fn load(dir: &Path, toml: &str) -> Scene {
    Scene::parse(toml, "test.toml", dir, &LoadLimits::default())
        .unwrap_or_else(|e| panic!("the scene loads: {e}"))
}

/// A fresh directory `name` with the level-3 icosphere in `s.off`, and the scene of it as the
/// mesh field `ball` at `resolution`.
fn icosphere_scene(name: &str, resolution: u32) -> (PathBuf, Scene) {
    let d = tmp(name);
    icosphere_off(&d, 3);
    let toml = format!("[fields]\nball = {{ mesh = \"s.off\", resolution = {resolution} }}\n");
    let scene = load(&d, &toml);
    (d, scene)
}

fn mesh_field(scene: &Scene) -> &Field {
    let f = &scene.fields[0];
    assert!(matches!(f.source, Source::Mesh(_)), "a mesh field");
    f
}

/// Checks every node of a one-mesh scene against an exact distance `exact`: within `tol` where
/// the exact distance is inside the band, and the right clamped value beyond it.
fn check_against(scene: &Scene, exact: impl Fn(DVec3) -> f64, tol: f64, what: &str) {
    let g = &scene.grid;
    let f = mesh_field(scene);
    let Source::Mesh(m) = &f.source else {
        unreachable!()
    };
    let band = m.sdf.band() as f64;
    let (mut inside, mut banded) = (0, 0);
    for k in 0..g.dims.z {
        for j in 0..g.dims.y {
            for i in 0..g.dims.x {
                let d = exact(g.node_world(i, j, k));
                let v = f.node_value(g, i, j, k) as f64;
                if d.abs() < band - tol {
                    banded += 1;
                    assert!(
                        (v - d).abs() <= tol,
                        "{what}: node ({i}, {j}, {k}): {v} but the exact distance is {d}"
                    );
                } else if d.abs() > band + tol {
                    assert_eq!(v, band.copysign(d), "{what}: node ({i}, {j}, {k}), d = {d}");
                }
                if v < 0.0 {
                    inside += 1;
                }
            }
        }
    }
    assert!(
        banded > 1000 && inside > 1000,
        "{what}: {banded} band nodes, {inside} inside"
    );
}

#[test]
fn an_icosphere_in_every_format_is_the_sphere_distance() {
    let d = tmp("icosphere");
    let (v, f) = icosphere_off(&d, 4);
    // The same sphere in every other format and encoding the loaders read.
    let others = [
        ("s.ply", ply_ascii(&v, &f)),
        ("b.ply", ply_binary(&v, &f, false)),
        ("be.ply", ply_binary(&v, &f, true)),
        ("s.ply.gz", gzip(&ply_ascii(&v, &f))),
        ("s.obj", obj(&v, &f, false).into_bytes()),
        ("s.stl", stl_ascii(&v, &f).into_bytes()),
        ("b.stl", stl_binary(&v, &f)),
    ];
    for (file, bytes) in &others {
        std::fs::write(d.join(file), bytes).unwrap();
    }
    // The flat triangles lie inside the sphere by at most R (1 − cos(half the angle of an
    // edge)); nodes are exact distances to them, up to f32.
    let tol = 0.02 * RADIUS / 10.0 + 1e-4;
    let sphere = |p: DVec3| (p - CENTRE).length() - RADIUS;
    let mut grids = vec![];
    for file in ["s.off"].into_iter().chain(others.iter().map(|o| o.0)) {
        let scene = load(
            &d,
            &format!("[fields]\nball = {{ mesh = \"{file}\", resolution = 48 }}\n"),
        );
        let g = &scene.grid;
        assert_eq!(g.dims, UVec3::splat(48), "{file}: a cube around a sphere");
        // The margin: band 3 + 2 voxels on every side.
        let h = g.frame.spacing.x;
        assert!(
            ((CENTRE.x - RADIUS) - g.frame.origin.x - 5.0 * h).abs() < 1e-3 * h,
            "{file}"
        );
        check_against(&scene, sphere, tol, file);
        grids.push(g.clone());
    }
    for g in &grids[1..] {
        assert!((g.frame.origin - grids[0].frame.origin).abs().max_element() < 1e-5);
    }
}

#[test]
fn a_mesh_on_a_rotated_file_grid_is_the_sphere_distance() {
    // A volume whose frame turns its grid by 36.87° about z gives the scene grid; the mesh is
    // sampled on it. A triangle's reach mapped into the grid through two corners of its world
    // box, not eight, leaves band nodes beside it unset (clamped to the band).
    let d = tmp("mesh-rotated-grid");
    let (v, f) = icosphere(4);
    write_off(&d.join("s.off"), &v, &f);
    let n = 48usize;
    let samples: Vec<u8> = std::iter::repeat_n(1.0f32.to_le_bytes(), n * n * n)
        .flatten()
        .collect();
    let mut nrrd = format!(
        "NRRD0004\ntype: float\ndimension: 3\nsizes: {n} {n} {n}\nspace: right-anterior-superior\nspace directions: (0.48,0.36,0) (-0.36,0.48,0) (0,0,0.6)\nspace origin: (-1,-21,-11.4)\nendian: little\nencoding: raw\n\n"
    )
    .into_bytes();
    nrrd.extend(samples);
    std::fs::write(d.join("box.nrrd"), nrrd).unwrap();
    let scene = load(
        &d,
        "csg = \"ball | open\"\n[fields]\nball = { mesh = \"s.off\" }\nopen = { file = \"box.nrrd\" }\n",
    );
    assert!(
        !scene.grid.frame.is_axis_aligned(),
        "the file's frame is kept"
    );
    let tol = 0.02 * RADIUS / 10.0 + 1e-4;
    check_against(
        &scene,
        |p| (p - CENTRE).length() - RADIUS,
        tol,
        "rotated grid",
    );
}

#[test]
fn a_cube_mesh_is_the_box_distance_and_a_small_hole_keeps_its_inside() {
    let d = tmp("cube");
    let (lo, hi) = (DVec3::new(-3.0, 0.0, 1.0), DVec3::new(17.0, 20.0, 21.0));
    let (v, f) = cube(lo, hi, 8, 0);
    write_off(&d.join("closed.off"), &v, &f);
    std::fs::write(d.join("closed.obj"), obj(&v, &f, true)).unwrap();
    let (v, f) = cube(lo, hi, 8, 1);
    write_off(&d.join("holed.off"), &v, &f);
    let exact = |p: DVec3| box_distance(p, lo, hi);
    for band in [3.0, 1.5] {
        let scene = load(
            &d,
            &format!("[fields]\nc = {{ mesh = \"closed.off\", resolution = 50, band = {band} }}\n"),
        );
        check_against(&scene, exact, 1e-4, &format!("closed cube, band {band}"));
    }
    let scene = load(
        &d,
        "[fields]\nc = { mesh = \"closed.obj\", resolution = 50 }\n",
    );
    check_against(&scene, exact, 1e-4, "closed cube of quads in OBJ");
    // The hole is one 2.5-unit quad, five voxels across: the winding number keeps the inside
    // inside and the outside outside; near the hole, only the distance changes.
    let scene = load(
        &d,
        "[fields]\nc = { mesh = \"holed.off\", resolution = 50 }\n",
    );
    let g = &scene.grid;
    let field = mesh_field(&scene);
    let mut wrong = 0;
    for k in 0..g.dims.z {
        for j in 0..g.dims.y {
            for i in 0..g.dims.x {
                let p = g.node_world(i, j, k);
                let e = exact(p);
                let v = field.node_value(g, i, j, k);
                if e.abs() > g.frame.spacing.x && (v < 0.0) != (e < 0.0) {
                    wrong += 1;
                }
            }
        }
    }
    assert_eq!(wrong, 0, "nodes with the wrong sign in the holed cube");
}

#[test]
fn cells_skip_sampling_only_where_every_node_has_the_constant() {
    let (_, scene) = icosphere_scene("bound", 64);
    let g = &scene.grid;
    let field = mesh_field(&scene);
    let n = g.cells_per_axis();
    let (mut constant, mut sampled) = (0, 0);
    for cz in 0..n.z {
        for cy in 0..n.y {
            for cx in 0..n.x {
                let lo = UVec3::new(cx, cy, cz) * g.cell;
                let hi = (lo + UVec3::splat(g.cell)).min(g.dims - UVec3::ONE);
                let Some((a, b)) = field.bound(g, lo, hi) else {
                    sampled += 1;
                    continue;
                };
                constant += 1;
                assert_eq!(a, b);
                for k in lo.z..=hi.z {
                    for j in lo.y..=hi.y {
                        for i in lo.x..=hi.x {
                            assert_eq!(field.node_value(g, i, j, k), a);
                        }
                    }
                }
            }
        }
    }
    assert!(
        constant > 0 && sampled > 0,
        "{constant} constant, {sampled} sampled"
    );
}

#[test]
fn a_mesh_on_a_scene_grid_renders_like_the_sphere() {
    let d = tmp("render");
    icosphere_off(&d, 4);
    let grid = "[grid]\ndims = [40, 40, 40]\norigin = [-11, -13, -8]\nspacing = 0.6\n";
    std::fs::write(
        d.join("mesh.toml"),
        format!("{grid}[fields]\nball = {{ mesh = \"s.off\" }}\n"),
    )
    .unwrap();
    std::fs::write(
        d.join("prim.toml"),
        format!("{grid}[fields]\nball = {{ sphere = {{ center = [1, -2, 3], radius = 10 }} }}\n"),
    )
    .unwrap();
    let depth = |scene: &str| {
        let o = isocast(
            &[
                "render", scene, "--width", "48", "--height", "48", "--eye", "30,20,40",
                "--target", "1,-2,3", "--depth", "d.pfm", "--out", "x.png",
            ],
            &d,
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        isocast::image::read_pfm(&d.join("d.pfm")).unwrap().3
    };
    let (a, b) = (depth("mesh.toml"), depth("prim.toml"));
    let mut hits = 0;
    let mut disagree = 0;
    for (x, y) in a.iter().zip(&b) {
        match (x.is_finite(), y.is_finite()) {
            (true, true) => {
                hits += 1;
                assert!((x - y).abs() < 0.15, "depth {x} against the sphere's {y}");
            }
            (false, false) => {}
            _ => disagree += 1,
        }
    }
    assert!(hits > 300, "{hits} hits");
    assert!(
        disagree <= 8,
        "{disagree} pixels hit one and miss the other"
    );
}

#[test]
fn voxelize_writes_the_field_as_nrrd() {
    let (d, scene) = icosphere_scene("voxelize", 40);
    let g = &scene.grid;
    let field = mesh_field(&scene);
    for encoding in ["raw", "gzip"] {
        let o = isocast(
            &[
                "voxelize",
                "s.off",
                "--resolution",
                "40",
                "--out",
                "s.nrrd",
                "--encoding",
                encoding,
            ],
            &d,
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let bytes = std::fs::read(d.join("s.nrrd")).unwrap();
        let end = bytes.windows(2).position(|w| w == b"\n\n").unwrap() + 2;
        let header = String::from_utf8(bytes[..end].to_vec()).unwrap();
        assert!(header.starts_with("NRRD0004\n"));
        assert!(header.contains(&format!("sizes: {} {} {}\n", g.dims.x, g.dims.y, g.dims.z)));
        assert!(header.contains(&format!("encoding: {encoding}\n")));
        let h = g.frame.spacing.x;
        assert!(header.contains(&format!(
            "space directions: ({h},0,0) (0,{h},0) (0,0,{h})\n"
        )));
        let o = g.frame.origin;
        assert!(header.contains(&format!("space origin: ({},{},{})\n", o.x, o.y, o.z)));
        let body = if encoding == "gzip" {
            let mut out = vec![];
            std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(&bytes[end..]), &mut out)
                .unwrap();
            out
        } else {
            bytes[end..].to_vec()
        };
        let n = (g.dims.x * g.dims.y * g.dims.z) as usize;
        assert_eq!(body.len(), 4 * n);
        for (idx, c) in body.chunks_exact(4).enumerate() {
            let (i, j, k) = (
                idx as u32 % g.dims.x,
                (idx as u32 / g.dims.x) % g.dims.y,
                idx as u32 / (g.dims.x * g.dims.y),
            );
            let want = field.node_value(g, i, j, k);
            assert_eq!(f32::from_le_bytes([c[0], c[1], c[2], c[3]]), want);
        }
    }
    // The dense volume is held to the budget.
    let o = isocast(
        &[
            "voxelize",
            "s.off",
            "--resolution",
            "2000",
            "--out",
            "big.nrrd",
            "--max-memory",
            "64",
        ],
        &d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("memory budget"));
    assert!(!d.join("big.nrrd").exists());
}

#[test]
fn broken_mesh_files_exit_2_naming_the_file() {
    let d = tmp("broken");
    let (v, f) = icosphere(1);
    let good_off = {
        let p = d.join("good.off");
        write_off(&p, &v, &f);
        std::fs::read_to_string(p).unwrap()
    };
    // Files cut at a line's end, so that only the missing rest is wrong.
    let lines_but = |text: &str, drop: usize| {
        let lines: Vec<&str> = text.lines().collect();
        (lines[..lines.len() - drop].join("\n") + "\n").into_bytes()
    };
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "range.off",
            b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n".to_vec(),
            "vertex 3",
        ),
        (
            "noface.off",
            b"OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n".to_vec(),
            "no faces",
        ),
        (
            "flat.off",
            b"OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n".to_vec(),
            "degenerate",
        ),
        (
            "nan.off",
            b"OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n".to_vec(),
            "finite",
        ),
        ("short.off", lines_but(&good_off, 4), "truncated"),
        ("empty.off", vec![], "empty"),
        (
            "huge.off",
            b"OFF\n1000000000000 5 0\n".to_vec(),
            "memory budget",
        ),
        ("notoff.off", b"PFF\n3 1 0\n".to_vec(), "OFF header"),
        (
            "short.ply",
            ply_binary(&v, &f, false)[..600].to_vec(),
            "PLY",
        ),
        (
            "huge.ply",
            ply_header("binary_little_endian", 1 << 40, 1).into_bytes(),
            "memory budget",
        ),
        (
            "noface.ply",
            {
                // The header without its face element and the face's list property.
                let t = String::from_utf8(ply_ascii(&v, &f)).unwrap();
                let cut = t.find("element face").unwrap();
                let rest = t.find("end_header").unwrap();
                format!("{}{}", &t[..cut], &t[rest..]).into_bytes()
            },
            "no faces",
        ),
        (
            "bad.ply.gz",
            b"\x1f\x8b\x08\x00garbage that is not deflate".to_vec(),
            "gzip",
        ),
        (
            "cut.ply.gz",
            gzip(&ply_ascii(&v, &f))[..200].to_vec(),
            "gzip",
        ),
        (
            "range.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".to_vec(),
            "OBJ",
        ),
        ("noface.obj", b"v 0 0 0\nv 1 0 0\n".to_vec(), "no faces"),
        ("short.stl", stl_binary(&v, &f)[..300].to_vec(), "truncated"),
        ("cut.stl", lines_but(&stl_ascii(&v, &f), 9), "truncated"),
        ("mesh.xyz", b"1 2 3\n".to_vec(), "unknown mesh format"),
    ];
    for (name, bytes, want) in &cases {
        std::fs::write(d.join(name), bytes).unwrap();
        let scene = one_field_scene(&d, "mesh", name);
        let o = isocast(&["info", &scene], &d);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(name),
            "{name}: the message names the file: {err}"
        );
        assert!(err.contains(want), "{name}: expected \"{want}\" in: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{name}: one line: {err}");
        // voxelize reads the same loaders.
        let o = isocast(&["voxelize", name, "--out", "x.nrrd"], &d);
        assert_eq!(o.status.code(), Some(2), "voxelize {name}");
        assert!(String::from_utf8_lossy(&o.stderr).contains(name));
    }
    std::fs::create_dir_all(d.join("dir.off")).unwrap();
    let text = "[fields]\nm = { mesh = \"dir.off\" }\n";
    scene_is_refused(&d, "info", "dir.toml", text, "directory");
    let o = isocast(&["voxelize", "good.off", "--out", "dir.off"], &d);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("dir.off: is a directory"));
    for bad in [
        ["--band", "1"],
        ["--resolution", "1"],
        ["--encoding", "zip"],
    ] {
        let o = isocast(
            &[&["voxelize", "good.off", "--out", "x.nrrd"][..], &bad].concat(),
            &d,
        );
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(bad[0]),
            "{bad:?}"
        );
    }
    // Scene keys: the settings are checked, and a resolution the grid would ignore is refused.
    for (toml, want) in [
        (
            "m = { mesh = \"good.off\", resolution = 9 }",
            "resolution 9",
        ),
        ("m = { mesh = \"good.off\", band = 1 }", "fields.m.band"),
        ("m = { mesh = \"good.off\", band = nan }", "fields.m.band"),
        (
            "m = { mesh = \"good.off\", type = \"u8\" }",
            "fields.m.type",
        ),
        (
            "m = { mesh = \"good.off\", grid = \"density\" }",
            "fields.m.grid",
        ),
        ("m = { mesh = \"missing.off\" }", "missing.off"),
        ("m = { file = \"good.off\", band = 2 }", "only mesh fields"),
    ] {
        let text = format!("[fields]\n{toml}\n");
        scene_is_refused(&d, "info", "keys.toml", &text, want);
    }
    let text =
        "[grid]\ndims = [20, 20, 20]\n[fields]\nm = { mesh = \"good.off\", resolution = 64 }\n";
    scene_is_refused(&d, "info", "grid.toml", text, "fields.m.resolution");
}

/// Renders a real mesh and checks that it is seen, that no node on the grid's faces is
/// inside (a sign that leaked through a hole would reach them), and returns the scene.
fn render_real(name: &str, file: &Path, lo: f64, hi: f64) -> Scene {
    let d = tmp(name);
    let toml = format!("[fields]\nm = {{ mesh = \"{}\" }}\n", file.display());
    std::fs::write(d.join("m.toml"), &toml).unwrap();
    let o = isocast(
        &[
            "render", "m.toml", "--width", "96", "--height", "96", "--stats", "--out", "m.png",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stats: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let hits = stats["hits"].as_f64().unwrap() / stats["rays"].as_f64().unwrap();
    assert!((lo..hi).contains(&hits), "{name}: hit fraction {hits}");
    let scene = load(&d, &toml);
    let g = &scene.grid;
    let f = mesh_field(&scene);
    for k in 0..g.dims.z {
        for j in 0..g.dims.y {
            for i in 0..g.dims.x {
                let face = [i, j, k].contains(&0)
                    || i == g.dims.x - 1
                    || j == g.dims.y - 1
                    || k == g.dims.z - 1;
                if face {
                    assert!(f.node_value(g, i, j, k) > 0.0, "{name}: ({i}, {j}, {k})");
                }
            }
        }
    }
    scene
}

#[test]
fn the_bunny_renders_and_its_body_is_inside() {
    let Some(file) = data_file("bunny.off") else {
        return;
    };
    let scene = render_real("bunny", &file, 0.1, 0.4);
    let g = &scene.grid;
    assert_eq!(g.dims.max_element(), 128);
    // The middle of the bunny's box lies in its body.
    let c = (g.dims - UVec3::ONE) / 2;
    let v = mesh_field(&scene).node_value(g, c.x, c.y, c.z);
    assert!(v < 0.0, "the bunny's middle has {v}");
}

#[test]
fn the_dragon_with_its_holes_renders() {
    let Some(file) = data_file("dragon_res2.ply.gz") else {
        return;
    };
    let scene = render_real("dragon", &file, 0.08, 0.4);
    let Source::Mesh(m) = &scene.fields[0].source else {
        unreachable!()
    };
    assert_eq!(m.sdf.triangles, 202_520);
    // The inside is a small part of the box, not half of it: no sign leaked.
    let g = &scene.grid;
    let f = &scene.fields[0];
    let mut inside = 0u64;
    for k in 0..g.dims.z {
        for j in 0..g.dims.y {
            for i in 0..g.dims.x {
                inside += (f.node_value(g, i, j, k) < 0.0) as u64;
            }
        }
    }
    let frac = inside as f64 / (g.dims.x * g.dims.y * g.dims.z) as f64;
    assert!((0.02..0.3).contains(&frac), "inside fraction {frac}");
}
