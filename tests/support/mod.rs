//! Shared test fixtures: a seeded generator, random scenes in the scene format, the bridge from
//! a parsed scene to the exact reference, and one-call renders.
#![allow(dead_code)]

pub mod ball;
pub mod exact;
pub mod rng;

pub use rng::Rng;

use std::path::{Path, PathBuf};

use glam::DVec3;
use isocast::accel::{AccelInfo, AccelOptions, DEFAULT_LEAF_CELLS, Isosurface};
use isocast::csg::Expr;
use isocast::field::{Primitive, Source};
use isocast::ray::Camera;
use isocast::render::{Frame, RenderOptions, Renderer};
use isocast::sample::SampleSettings;
use isocast::scene::{CameraSpec, LoadLimits, Scene};
use isocast::traverse;

fn v3(v: DVec3) -> String {
    format!("[{}, {}, {}]", v.x, v.y, v.z)
}

/// A random CSG scene of spheres, boxes, cylinders, planes and tori on a 64³ grid, features no
/// thinner than a few voxels, written in the scene format.
pub fn random_scene_toml(rng: &mut Rng) -> String {
    let c = DVec3::splat(32.0);
    let n = 2 + rng.below(3);
    let mut fields = String::new();
    for i in 0..n {
        let p = c + rng.unit() * rng.range(0.0, 12.0);
        let def = match rng.below(6) {
            0 | 5 => format!(
                "sphere = {{ center = {}, radius = {} }}",
                v3(p),
                rng.range(8.0, 20.0)
            ),
            1 => {
                let h = DVec3::new(
                    rng.range(5.0, 18.0),
                    rng.range(5.0, 18.0),
                    rng.range(5.0, 18.0),
                );
                format!("box = {{ min = {}, max = {} }}", v3(p - h), v3(p + h))
            }
            2 => {
                let height = if rng.below(2) == 0 {
                    String::new()
                } else {
                    format!(", height = {}", rng.range(15.0, 50.0))
                };
                format!(
                    "cylinder = {{ center = {}, axis = {}, radius = {}{height} }}",
                    v3(p),
                    v3(rng.unit()),
                    rng.range(4.0, 12.0)
                )
            }
            3 => format!(
                "plane = {{ point = {}, normal = {} }}",
                v3(p),
                v3(rng.unit() * rng.range(0.5, 3.0))
            ),
            _ => format!(
                "torus = {{ center = {}, axis = {}, major = {}, minor = {} }}",
                v3(p),
                v3(rng.unit()),
                rng.range(10.0, 16.0),
                rng.range(3.0, 6.0)
            ),
        };
        fields += &format!("f{i} = {{ {def} }}\n");
    }
    let csg = random_csg(rng, 0, n);
    format!("csg = \"{csg}\"\n[grid]\ndims = [64, 64, 64]\n[fields]\n{fields}")
}

fn random_csg(rng: &mut Rng, lo: usize, hi: usize) -> String {
    if hi - lo == 1 {
        return if rng.below(8) == 0 {
            format!("!f{lo}")
        } else {
            format!("f{lo}")
        };
    }
    let mid = lo + 1 + rng.below(hi - lo - 1);
    let op = ["|", "&", "-", "|"][rng.below(4)];
    format!(
        "({} {op} {})",
        random_csg(rng, lo, mid),
        random_csg(rng, mid, hi)
    )
}

/// A camera outside the grid looking at its middle.
pub fn random_camera(rng: &mut Rng, scene: &Scene) -> CameraSpec {
    let g = &scene.grid;
    let centre = (g.world_min() + g.world_max()) * 0.5;
    let size = (g.world_max() - g.world_min()).length();
    CameraSpec {
        eye: centre + rng.unit() * size * rng.range(1.0, 1.6),
        target: centre + rng.unit() * size * 0.05,
        up: rng.unit(),
        fov_y: rng.range(35.0, 55.0),
    }
}

pub fn parse(text: &str) -> Scene {
    Scene::parse(text, "test.toml", Path::new("."), &LoadLimits::default())
        .expect("test scenes parse")
}

pub fn builtin(name: &str) -> Scene {
    Scene::load(name, &LoadLimits::default()).expect("built-in scenes load")
}

/// The scene's primitives and CSG in the exact reference's terms.
pub fn to_exact(scene: &Scene) -> (Vec<exact::Prim>, exact::Csg) {
    let prims = scene
        .fields
        .iter()
        .map(|f| {
            assert_eq!(f.iso, 0.0, "the reference knows no isovalue offsets");
            match &f.source {
                Source::Primitive(p) => match *p {
                    Primitive::Sphere { center, radius } => exact::Prim::Sphere { center, radius },
                    Primitive::Box { min, max } => exact::Prim::Box { min, max },
                    Primitive::Cylinder {
                        center,
                        axis,
                        radius,
                        height,
                    } => exact::Prim::Cylinder {
                        center,
                        axis,
                        radius,
                        height,
                    },
                    Primitive::Plane { point, normal } => exact::Prim::Plane { point, normal },
                    Primitive::Torus {
                        center,
                        axis,
                        major,
                        minor,
                    } => exact::Prim::Torus {
                        center,
                        axis,
                        major,
                        minor,
                    },
                },
                Source::Volume(_) | Source::Vdb(_) => panic!("the reference has no volumes"),
                Source::Mesh(_) => panic!("the reference has no meshes"),
            }
        })
        .collect();
    (prims, csg_to_exact(&scene.csg))
}

fn csg_to_exact(e: &Expr) -> exact::Csg {
    use exact::Csg as C;
    match e {
        Expr::Field(i) => C::Leaf(*i),
        Expr::Not(a) => C::Not(Box::new(csg_to_exact(a))),
        Expr::Union(a, b) => C::Union(Box::new(csg_to_exact(a)), Box::new(csg_to_exact(b))),
        Expr::Inter(a, b) => C::Inter(Box::new(csg_to_exact(a)), Box::new(csg_to_exact(b))),
        Expr::Diff(a, b) => C::Diff(Box::new(csg_to_exact(a)), Box::new(csg_to_exact(b))),
    }
}

pub fn options(width: u32, height: u32, traversal: &str) -> RenderOptions {
    let traversal = traverse::find(traversal).expect("known traversal mode");
    RenderOptions {
        threads: 2,
        keep_depth: true,
        keep_normals: true,
        ..RenderOptions::new(width, height, traversal, SampleSettings::default())
    }
}

pub fn build(scene: &Scene) -> Isosurface {
    build_with(scene, DEFAULT_LEAF_CELLS)
}

/// The default structure with at most `leaf_cells` cells per leaf.
pub fn build_with(scene: &Scene, leaf_cells: u32) -> Isosurface {
    let kd = isocast::accel::find(isocast::accel::DEFAULT_ACCEL).expect("registered");
    build_accel(scene, kd, leaf_cells)
}

pub fn build_accel(scene: &Scene, accel: &AccelInfo, leaf_cells: u32) -> Isosurface {
    isocast::build(scene, accel, &AccelOptions { leaf_cells })
        .expect("test scenes build")
        .0
}

pub fn camera_for(scene: &Scene, spec: Option<&CameraSpec>, width: u32, height: u32) -> Camera {
    let spec = spec
        .cloned()
        .or(scene.camera.clone())
        .unwrap_or_else(|| Camera::framing(&scene.grid, 40.0));
    Camera::new(&spec, width, height)
}

pub fn render(iso: &Isosurface, scene: &Scene, camera: &Camera, opts: &RenderOptions) -> Frame {
    let lights = vec![camera.default_light(camera.eye + camera.forward * 50.0)];
    Renderer::new(iso, camera, &lights, &scene.material, opts)
        .render()
        .expect("renders")
}

/// How a render compares with the exact reference.
#[derive(Debug)]
pub struct Comparison {
    pub pixels: usize,
    /// Pixels where one hits and the other does not.
    pub mismatched: usize,
    /// Of those, pixels that are not on a silhouette: their 3×3 neighbourhood in the reference
    /// is all hits or all misses, and the reference does not merely graze a sliver thinner
    /// than a voxel there (an edge seen from the side).
    pub mismatched_off_silhouette: usize,
    pub reference_hits: usize,
    pub depth_median: f64,
    pub depth_p95: f64,
    pub normal_median_deg: f64,
    pub normal_p95_deg: f64,
}

pub fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// The exact first hit in the grid box (distance and outward normal) of every pixel's ray of
/// a `w × h` camera, row by row.
pub fn exact_hits(scene: &Scene, camera: &Camera, w: u32, h: u32) -> Vec<Option<(f64, DVec3)>> {
    let (prims, csg) = to_exact(scene);
    let g = &scene.grid;
    let pixels = (0..h).flat_map(|row| (0..w).map(move |col| (col, row)));
    pixels
        .map(|(col, row)| {
            let ray = camera.ray(col, row);
            exact::first_hit(
                &csg,
                &prims,
                ray.origin,
                ray.dir,
                g.world_min(),
                g.world_max(),
            )
        })
        .collect()
}

/// Compares a frame with the exact first hits of the same camera's rays; depth errors are in
/// voxels (world distance over the smallest spacing).
pub fn compare(scene: &Scene, camera: &Camera, frame: &Frame) -> Comparison {
    let (prims, csg) = to_exact(scene);
    let g = &scene.grid;
    let (w, h) = (frame.width as usize, frame.height as usize);
    let ref_hit = exact_hits(scene, camera, frame.width, frame.height);
    let voxel = g.frame.min_voxel();
    let (mut mismatched, mut off_sil) = (0, 0);
    let mut depth_err = vec![];
    let mut normal_err = vec![];
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            let ours = frame.depth[i].is_finite();
            match (ref_hit[i], ours) {
                (Some((t, n)), true) => {
                    depth_err.push((frame.depth[i] as f64 - t).abs() / voxel);
                    let m = DVec3::from_array(frame.normals[i].map(|x| x as f64));
                    normal_err.push(m.dot(n).clamp(-1.0, 1.0).acos().to_degrees());
                }
                (None, false) => {}
                (r, _) => {
                    mismatched += 1;
                    if let Some((t, _)) = r {
                        let ray = camera.ray(col as u32, row as u32);
                        let thin = exact::csg_spans(&csg, &prims, ray.origin, ray.dir)
                            .iter()
                            .any(|s| s.t0 <= t + 1e-9 && t <= s.t1 && s.t1 - t < voxel);
                        if thin {
                            continue;
                        }
                    }
                    let mut kinds = [false; 2];
                    for dy in -1i64..=1 {
                        for dx in -1i64..=1 {
                            let (x, y) = (col as i64 + dx, row as i64 + dy);
                            if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                                kinds[ref_hit[y as usize * w + x as usize].is_some() as usize] =
                                    true;
                            }
                        }
                    }
                    if !(kinds[0] && kinds[1]) {
                        off_sil += 1;
                    }
                }
            }
        }
    }
    Comparison {
        pixels: w * h,
        mismatched,
        mismatched_off_silhouette: off_sil,
        reference_hits: ref_hit.iter().filter(|h| h.is_some()).count(),
        depth_median: percentile(&mut depth_err, 0.5),
        depth_p95: percentile(&mut depth_err, 0.95),
        normal_median_deg: percentile(&mut normal_err.clone(), 0.5),
        normal_p95_deg: percentile(&mut normal_err, 0.95),
    }
}

/// Runs the real binary in `dir`.
pub fn isocast(args: &[&str], dir: &Path) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_isocast"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the binary runs")
}

/// What a run printed on its standard error.
pub fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A fresh scratch directory for one test.
pub fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("isocast-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes the scene `{file}.toml` in `dir`, whose one field `v` is `{ key = "file" }` (`key`:
/// `file` or `mesh`); returns the scene's name.
pub fn one_field_scene(dir: &Path, key: &str, file: &str) -> String {
    let scene = format!("{file}.toml");
    let text = format!("[fields]\nv = {{ {key} = \"{file}\" }}\n");
    std::fs::write(dir.join(&scene), text).unwrap();
    scene
}

/// Writes `text` as the scene `name` in `dir` and runs `command` (`info`, `render`) on it: it
/// must exit 2 with a message that says `word`.
pub fn scene_is_refused(dir: &Path, command: &str, name: &str, text: &str, word: &str) {
    std::fs::write(dir.join(name), text).unwrap();
    let o = isocast(&[command, name], dir);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{name} ({text}): {err}");
    assert!(
        err.contains(word),
        "{name} ({text}): expected \"{word}\" in: {err}"
    );
}

/// Renders `scene` in `dir` with the command-line camera options `camera`; returns the bits of
/// its depth map.
pub fn depth_bits(dir: &Path, scene: &str, camera: &[&str]) -> Vec<u32> {
    let args = ["render", scene, "--depth", "d.pfm", "--out", "x.png"];
    let o = isocast(&[&args[..], camera].concat(), dir);
    assert!(
        o.status.success(),
        "{scene}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let (_, _, _, d) = isocast::image::read_pfm(&dir.join("d.pfm")).unwrap();
    d.iter().map(|x| x.to_bits()).collect()
}

/// Each of `names` (volume files in `d`, rendered as a scene's one field) shows the surface
/// of the depth map `want` within the bounds that `shifted` meets, the same surface sampled
/// on an axis-aligned grid half a voxel off `want`'s: depths within twice its worst difference
/// (and 0.15), at most 8 pixels more than it on the outline hit by one of the two only.
pub fn renders_near(d: &Path, names: &[&str], shifted: &str, want: &[u32], camera: &[&str]) {
    let compare = |name: &str| {
        let got = depth_bits(d, &one_field_scene(d, "file", name), camera);
        let (mut worst, mut outline, mut both) = (0f32, 0, 0);
        for (g, w) in got.iter().zip(want) {
            let (g, w) = (f32::from_bits(*g), f32::from_bits(*w));
            match (g.is_finite(), w.is_finite()) {
                (true, true) => {
                    both += 1;
                    worst = worst.max((g - w).abs());
                }
                (false, false) => {}
                _ => outline += 1,
            }
        }
        (worst, outline, both)
    };
    let (bound, bound_outline, _) = compare(shifted);
    for name in names {
        let (worst, outline, both) = compare(name);
        assert!(both > 100, "{name}: the surface is seen ({both} pixels)");
        assert!(
            worst <= 0.15 && worst <= 2.0 * bound.max(0.005),
            "{name}: depth within {worst} of the reference's (an axis-aligned grid: {bound})"
        );
        assert!(
            outline <= bound_outline + 8,
            "{name}: {outline} pixels hit by one only (an axis-aligned grid: {bound_outline})"
        );
    }
}

/// Each `(file name, bytes, word)` as the one `file` field of a scene: `render` must exit 2
/// within seconds, without a panic, with a message naming the file and saying `word`. Then a
/// directory named like a `.{ext}` file in place of one.
pub fn broken_files_are_refused(d: &Path, cases: &[(&str, Vec<u8>, &str)], ext: &str) {
    for (name, bytes, word) in cases {
        std::fs::write(d.join(name), bytes).unwrap();
        let scene = one_field_scene(d, "file", name);
        let start = std::time::Instant::now();
        let o = isocast(&["render", &scene, "--width", "8", "--height", "8"], d);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(name) && err.contains(word),
            "{name}: the message names the file and says '{word}': {err}"
        );
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(start.elapsed().as_secs() < 5, "{name} is refused quickly");
    }
    let dir = format!("dir.{ext}");
    std::fs::create_dir_all(d.join(&dir)).unwrap();
    let text = format!("[fields]\nv = {{ file = \"{dir}\" }}\n");
    scene_is_refused(d, "render", "dir.toml", &text, "directory");
}

/// The real data's directory: `ISOCAST_DATA`, default `../shared/data` from the crate root.
pub fn data_dir() -> PathBuf {
    std::env::var("ISOCAST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from("../shared/data"))
}

/// The data directory's `file` as a canonical path, or `None` (the calling test skips) when it
/// is not there.
pub fn data_file(file: &str) -> Option<PathBuf> {
    has_data(file).then(|| data_dir().join(file).canonicalize().unwrap())
}

/// Whether the data directory holds `file`; if not, prints why the calling test skips.
pub fn has_data(file: &str) -> bool {
    let path = data_dir().join(file);
    let there = path.is_file();
    if !there {
        eprintln!(
            "skipped: {} is not there (set ISOCAST_DATA to the data directory)",
            path.display()
        );
    }
    there
}

/// The least and greatest values of field `f` at the nodes `lo..=hi` of grid `g`, node by node.
pub fn node_range(
    f: &isocast::field::Field,
    g: &isocast::field::Grid,
    lo: glam::UVec3,
    hi: glam::UVec3,
) -> (f32, f32) {
    let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
    for k in lo.z..=hi.z {
        for j in lo.y..=hi.y {
            for i in lo.x..=hi.x {
                let v = f.node_value(g, i, j, k);
                min = min.min(v);
                max = max.max(v);
            }
        }
    }
    (min, max)
}
