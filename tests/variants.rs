//! Every structure with every traversal mode agrees with the brute-force `linear` list traced
//! one ray at a time, hit for hit, on the built-in scenes and on seeded random scenes and
//! cameras, at several leaf sizes.

mod support;

use isocast::accel::{ACCELS, Isosurface};
use isocast::ray::Camera;
use isocast::render::Frame;
use isocast::scene::Scene;
use isocast::traverse::TRAVERSALS;
use support::*;

/// Every structure built over `scene` with `leaf` cells per leaf, each checked valid.
fn every_accel(scene: &Scene, leaf: u32) -> Vec<(&'static str, Isosurface)> {
    ACCELS
        .iter()
        .map(|a| {
            let iso = build_accel(scene, a, leaf);
            iso.accel.validate(&iso.cells).expect("valid structure");
            (a.name, iso)
        })
        .collect()
}

/// Renders with every structure and mode and checks each against `linear` with `single`.
fn agree_all(label: &str, scene: &Scene, isos: &[(&str, Isosurface)], cam: &Camera) -> Frame {
    let (w, h) = (cam.width, cam.height);
    let linear = &isos.iter().find(|(n, _)| *n == "linear").expect("linear").1;
    let want = render(linear, scene, cam, &options(w, h, "single"));
    for (name, iso) in isos {
        for t in TRAVERSALS {
            let got = render(iso, scene, cam, &options(w, h, t.name));
            agree(&format!("{label} {name} {}", t.name), &want, &got);
        }
    }
    want
}

fn agree(label: &str, a: &isocast::render::Frame, b: &isocast::render::Frame) {
    for (i, (da, db)) in a.depth.iter().zip(&b.depth).enumerate() {
        assert_eq!(
            da.is_finite(),
            db.is_finite(),
            "{label}: pixel {i} hits in one and not the other"
        );
        if da.is_finite() {
            // Both sample the same cells over the same segments; only the order in which a tie
            // at a shared cell face is met could differ, and that leaves the depth alone.
            assert!(
                (da - db).abs() <= 1e-4 * da.abs().max(1.0),
                "{label}: pixel {i} depth {da} vs {db}"
            );
        }
    }
}

#[test]
fn variants_agree_with_linear_on_builtin_scenes() {
    let mut rng = Rng::new(11);
    for b in isocast::scene::BUILTIN {
        let scene = builtin(b.name);
        let spec = random_camera(&mut rng, &scene);
        for leaf in [1, 2, 4, 16, 100_000] {
            let isos = every_accel(&scene, leaf);
            for cam in [
                camera_for(&scene, None, 32, 24),
                camera_for(&scene, Some(&spec), 32, 24),
            ] {
                agree_all(&format!("{} leaf {leaf}", b.name), &scene, &isos, &cam);
            }
        }
    }
}

#[test]
fn variants_agree_with_linear_on_random_scenes() {
    let mut rng = Rng::new(99);
    for k in 0..12 {
        let scene = parse(&random_scene_toml(&mut rng));
        let spec = random_camera(&mut rng, &scene);
        let leaf = [1, 3, 8][k % 3];
        let isos = every_accel(&scene, leaf);
        let cam = camera_for(&scene, Some(&spec), 32, 24);
        agree_all(&format!("random {k}"), &scene, &isos, &cam);
    }
}

/// Cameras looking exactly along the axes: rays run along grid and split planes, and two
/// direction components are zero for the central pixel.
#[test]
fn axis_aligned_views_agree() {
    use glam::DVec3;
    use isocast::scene::CameraSpec;
    for name in [
        "sphere-minus-cylinders",
        "drilled-blocks",
        "box-minus-sphere",
    ] {
        let scene = builtin(name);
        let isos = every_accel(&scene, 2);
        for (dir, up) in [
            (DVec3::X, DVec3::Y),
            (DVec3::NEG_Y, DVec3::Z),
            (DVec3::Z, DVec3::Y),
        ] {
            // An odd image size puts the middle pixel's ray exactly on the axis through the
            // centre, which lies on split planes at 32.
            let spec = CameraSpec {
                eye: DVec3::splat(32.0) - dir * 120.0,
                target: DVec3::splat(32.0),
                up,
                fov_y: 40.0,
            };
            let cam = camera_for(&scene, Some(&spec), 33, 33);
            let mid = cam.ray(16, 16);
            assert_eq!(
                (mid.dir - dir).length(),
                0.0,
                "the middle ray runs along the axis"
            );
            let want = agree_all(&format!("{name} along {dir}"), &scene, &isos, &cam);
            assert!(want.hits > 0);
        }
    }
}

/// Tiles are gathered in order and each writes only its own pixels: every thread count gives
/// the same image, depth and normals bit for bit.
#[test]
fn thread_count_does_not_change_the_image() {
    let scene = builtin("sphere-minus-cylinders");
    let iso = build(&scene);
    let cam = camera_for(&scene, None, 70, 45);
    for v in TRAVERSALS {
        let mut o = options(70, 45, v.name);
        o.shadows = true;
        o.threads = 1;
        let one = render(&iso, &scene, &cam, &o);
        for threads in [2, 3, 7] {
            o.threads = threads;
            let many = render(&iso, &scene, &cam, &o);
            assert_eq!(one.rgb, many.rgb, "{} with {threads} threads", v.name);
            let bits = |f: &isocast::render::Frame| {
                f.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>()
            };
            assert_eq!(bits(&one), bits(&many));
            assert_eq!(one.normals, many.normals);
        }
    }
}

/// The maps are made only where kept: without them the image is the same bit for bit and the
/// maps are empty; with one of them, that one alone; depth shading makes the depth it reads.
#[test]
fn maps_not_kept_change_nothing_but_the_maps() {
    use isocast::render::ShadeMode;
    let scene = builtin("box-minus-sphere");
    let iso = build(&scene);
    let cam = camera_for(&scene, None, 61, 37);
    for shade in [ShadeMode::Phong, ShadeMode::Depth] {
        let mut o = options(61, 37, "packet");
        o.shade = shade;
        let all = render(&iso, &scene, &cam, &o);
        assert_eq!(all.depth.len(), 61 * 37);
        assert_eq!(all.normals.len(), 61 * 37);
        for (keep_depth, keep_normals) in [(false, false), (true, false), (false, true)] {
            (o.keep_depth, o.keep_normals) = (keep_depth, keep_normals);
            let f = render(&iso, &scene, &cam, &o);
            assert_eq!(
                f.rgb, all.rgb,
                "{shade:?}, depth {keep_depth}, normals {keep_normals}"
            );
            assert_eq!(f.hits, all.hits);
            let depth_made = keep_depth || shade == ShadeMode::Depth;
            let bits = |d: &[f32]| d.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            if depth_made {
                assert_eq!(bits(&f.depth), bits(&all.depth));
            } else {
                assert!(f.depth.is_empty());
            }
            if keep_normals {
                assert_eq!(f.normals, all.normals);
            } else {
                assert!(f.normals.is_empty());
            }
        }
    }
}
