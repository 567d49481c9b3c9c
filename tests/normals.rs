//! Normal methods against the exact normals of the primitive scenes, and the `smooth` method's
//! continuity across voxel faces, where the trilinear gradient jumps: the measured errors are
//! printed (`--nocapture`) and asserted with margin. `smooth` goes pixel by pixel on every path,
//! so every structure and traversal mode gives the same normals bit for bit.

mod support;

use glam::DVec3;
use isocast::accel::ACCELS;
use isocast::ray::Camera;
use isocast::render::{Frame, RenderOptions};
use isocast::scene::{BUILTIN, CameraSpec, Scene};
use isocast::shade::{NORMALS, NormalMethod};
use isocast::traverse::TRAVERSALS;
use support::exact::{self, Prim};
use support::*;

fn options_with(w: u32, h: u32, traversal: &str, normals: NormalMethod) -> RenderOptions {
    RenderOptions {
        normals,
        ..options(w, h, traversal)
    }
}

/// Distances from `p` to the smooth pieces of a primitive's surface (a box's six face planes,
/// a capped cylinder's side and caps): a point near two of them is near an edge.
fn piece_distances(prim: &Prim, p: DVec3) -> Vec<f64> {
    match *prim {
        Prim::Box { min, max } => (0..3)
            .flat_map(|a| [(p[a] - min[a]).abs(), (p[a] - max[a]).abs()])
            .collect(),
        Prim::Cylinder {
            center,
            axis,
            radius,
            height: Some(height),
        } => {
            let a = axis.normalize();
            let h = (p - center).dot(a);
            let radial = ((p - center) - h * a).length() - radius;
            vec![radial.abs(), (h.abs() - 0.5 * height).abs()]
        }
        _ => vec![exact::prim_distance(prim, p).abs()],
    }
}

/// Angle errors in degrees of a frame's normals against the exact normals of the same rays, at
/// the pixels where both hit within a tenth of a voxel in depth and the exact hit is more than
/// `edge` voxels from any second piece of surface (a CSG or box edge, where the deciding field
/// changes and every method's normal turns over a voxel).
fn angle_errors(scene: &Scene, camera: &Camera, frame: &Frame, edge: f64) -> Vec<f64> {
    let (prims, _) = to_exact(scene);
    let voxel = scene.grid.frame.min_voxel();
    let hits = exact_hits(scene, camera, frame.width, frame.height);
    let mut out = vec![];
    for row in 0..frame.height {
        for col in 0..frame.width {
            let i = (row * frame.width + col) as usize;
            let ray = camera.ray(col, row);
            let Some((t, n)) = hits[i] else {
                continue;
            };
            if ((frame.depth[i] as f64 - t) / voxel).abs() > 0.1 {
                continue;
            }
            let p = ray.origin + ray.dir * t;
            let near = prims
                .iter()
                .flat_map(|prim| piece_distances(prim, p))
                .filter(|&d| d < edge * voxel)
                .count();
            if near > 1 {
                continue;
            }
            let m = DVec3::from_array(frame.normals[i].map(f64::from));
            out.push(m.dot(n).clamp(-1.0, 1.0).acos().to_degrees());
        }
    }
    out
}

struct Errors {
    mean: f64,
    p99: f64,
    max: f64,
    pixels: usize,
}

fn errors(scene_name: &str, method: NormalMethod, size: u32) -> Errors {
    let scene = builtin(scene_name);
    let iso = build(&scene);
    let cam = camera_for(&scene, None, size, size);
    let frame = render(
        &iso,
        &scene,
        &cam,
        &options_with(size, size, "packet", method),
    );
    // Past 2.5 voxels from an edge, no method's stencil reaches over it (`smooth` reads
    // nodes up to two voxels from the hit).
    let mut e = angle_errors(&scene, &cam, &frame, 2.5);
    let mean = e.iter().sum::<f64>() / e.len() as f64;
    let max = e.iter().copied().fold(0.0, f64::max);
    Errors {
        mean,
        p99: percentile(&mut e, 0.99),
        max,
        pixels: e.len(),
    }
}

#[test]
fn smooth_normals_are_close_to_the_exact_ones() {
    // Mean, p99 and max angle error (degrees) per scene and method, away from edges.
    let mut table = std::collections::HashMap::new();
    // The thin sheet's two faces are closer than a voxel, so all of it is edge.
    for b in BUILTIN.iter().filter(|b| b.name != "thin-sheet") {
        for n in NORMALS {
            let e = errors(b.name, n.method, 256);
            println!(
                "{:<24} {:<13} mean {:.4} p99 {:.4} max {:.4} ({} pixels)",
                b.name, n.name, e.mean, e.p99, e.max, e.pixels
            );
            assert!(
                e.pixels > 1000,
                "{} {}: {} pixels",
                b.name,
                n.name,
                e.pixels
            );
            table.insert((b.name, n.name), e);
        }
    }
    let at = |scene: &'static str, method: &'static str| &table[&(scene, method)];
    // A plane's distance is linear, so node differences, one-sided ones too, are exact.
    assert!(at("diagonal", "smooth").max < 0.01);
    // Within a measured tolerance everywhere (largest measured: 0.29°), and on the curved
    // scenes much nearer on average than the trilinear gradient (measured: 4% to 7% of it).
    for b in BUILTIN.iter().filter(|b| b.name != "thin-sheet") {
        let (s, g) = (at(b.name, "smooth"), at(b.name, "gradient"));
        assert!(s.max < 0.5, "{}: smooth max {}", b.name, s.max);
        if b.name != "diagonal" {
            assert!(
                s.mean < 0.15 * g.mean,
                "{}: {} vs {}",
                b.name,
                s.mean,
                g.mean
            );
        }
    }
}

/// The angle in degrees between two unit normals.
fn angle(a: [f32; 3], b: [f32; 3]) -> f64 {
    let (a, b) = (
        DVec3::from_array(a.map(f64::from)),
        DVec3::from_array(b.map(f64::from)),
    );
    a.dot(b).clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn smooth_normals_do_not_jump_at_voxel_faces() {
    // One image row through the sphere, seen along −z: about 0.01 voxel between hits, so the
    // hits cross each voxel face between two pixels; y = 35.3 keeps them off y faces.
    let scene = builtin("sphere");
    let iso = build(&scene);
    let (w, h) = (4096, 1);
    let spec = CameraSpec {
        eye: DVec3::new(32.0, 35.3, 120.0),
        target: DVec3::new(32.0, 35.3, 32.0),
        up: DVec3::Y,
        // The row spans x from 10 to 54 at the sphere's front.
        fov_y: 2.0 * (22.0 / 68.0 / w as f64).atan().to_degrees(),
    };
    let cam = Camera::new(&spec, w, h);
    let step = |method: NormalMethod| {
        let frame = render(&iso, &scene, &cam, &options_with(w, h, "packet", method));
        // Per pair of neighbouring hits on the front cap, the normal's turn, split by whether
        // the pair lies in one voxel or across a face (of x, or of z where the cap curves).
        let (mut inside, mut across) = (vec![], vec![]);
        let mut last: Option<(DVec3, [f32; 3])> = None;
        for col in 0..w {
            let i = col as usize;
            if !frame.depth[i].is_finite() {
                last = None;
                continue;
            }
            let p = cam.ray(col, 0).origin + cam.ray(col, 0).dir * frame.depth[i] as f64;
            let here = (p, frame.normals[i]);
            // The cap where the surface faces the eye within 60°, away from the silhouette.
            if (p.x - 32.0).abs() < 15.0
                && let Some((q, n)) = last
            {
                let turn = angle(n, here.1);
                if q.floor() == p.floor() {
                    inside.push(turn);
                } else {
                    across.push(turn);
                }
            }
            last = Some(here);
        }
        assert!(
            across.len() >= 25 && inside.len() > 2000,
            "{}",
            across.len()
        );
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        (max(&inside), max(&across))
    };
    println!("largest turn between neighbouring hits, degrees:");
    for n in NORMALS {
        let (inside, across) = step(n.method);
        println!(
            "{:<13} in a voxel {inside:.5}, across a face {across:.5}",
            n.name
        );
    }
    let (g_inside, g_across) = step(NormalMethod::Gradient);
    let (s_inside, s_across) = step(NormalMethod::Smooth);
    // The gradient jumps at faces; smooth turns no faster across a face than inside a voxel.
    assert!(
        g_across > 5.0 * g_inside,
        "gradient: {g_across} vs {g_inside}"
    );
    assert!(
        s_across < 0.1 * g_across,
        "smooth {s_across} vs gradient {g_across}"
    );
    assert!(
        s_across < 2.0 * s_inside,
        "smooth: {s_across} vs {s_inside}"
    );
}

#[test]
fn smooth_normals_agree_on_every_structure_and_mode() {
    let mut rng = Rng::new(29);
    for b in BUILTIN {
        let scene = builtin(b.name);
        let spec = random_camera(&mut rng, &scene);
        for cam in [
            camera_for(&scene, None, 40, 30),
            camera_for(&scene, Some(&spec), 40, 30),
        ] {
            let opts = |t: &str| options_with(cam.width, cam.height, t, NormalMethod::Smooth);
            let linear = ACCELS.iter().find(|a| a.name == "linear").expect("listed");
            let want = render(
                &build_accel(&scene, linear, 4),
                &scene,
                &cam,
                &opts("single"),
            );
            assert!(want.hits > 0, "{}", b.name);
            for a in ACCELS {
                for leaf in [1, 4] {
                    let iso = build_accel(&scene, a, leaf);
                    for t in TRAVERSALS {
                        let got = render(&iso, &scene, &cam, &opts(t.name));
                        let label = format!("{} {} leaf {leaf} {}", b.name, a.name, t.name);
                        assert_eq!(got.depth, want.depth, "{label}: depth");
                        assert_eq!(got.normals, want.normals, "{label}: normals");
                        assert_eq!(got.rgb, want.rgb, "{label}: image");
                    }
                }
            }
        }
    }
}
