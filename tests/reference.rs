//! Renders against exact answers: depth and normals of the built-in scenes and of seeded random
//! CSG scenes from random cameras, compared with the analytic ray / CSG intersections of
//! `support::exact`. The bounds are those of the outside check: hit or miss may differ only
//! near silhouettes (at most 1% of pixels), median depth error ≤ 0.05 voxel, 95th percentile
//! ≤ 0.5 voxel, median normal error ≤ 3°.

mod support;

use glam::DVec3;
use isocast::ray::Camera;
use isocast::render::RenderOptions;
use isocast::sample::{Refine, SampleSettings};
use isocast::scene::{CameraSpec, Scene};
use support::*;

/// The built-in scenes held to the bounds (`thin-sheet`, thinner than a voxel, is pinned on its
/// own below).
const SCENES: [&str; 5] = [
    "sphere",
    "box-minus-sphere",
    "drilled-blocks",
    "sphere-minus-cylinders",
    "diagonal",
];

fn check(label: &str, c: &Comparison) {
    eprintln!("{label}: {c:?}");
    assert!(
        c.mismatched as f64 <= 0.01 * c.pixels as f64,
        "{label}: {} of {} pixels differ in hit or miss",
        c.mismatched,
        c.pixels
    );
    assert_eq!(
        c.mismatched_off_silhouette, 0,
        "{label}: a hit or miss differs away from a silhouette"
    );
    assert!(
        c.depth_median <= 0.05,
        "{label}: median depth error {} voxels",
        c.depth_median
    );
    assert!(
        c.depth_p95 <= 0.5,
        "{label}: p95 depth error {} voxels",
        c.depth_p95
    );
    assert!(
        c.normal_median_deg <= 3.0,
        "{label}: median normal error {}°",
        c.normal_median_deg
    );
}

#[test]
fn builtin_scenes_match_exact_intersections() {
    let mut rng = Rng::new(7);
    for name in SCENES {
        let scene = builtin(name);
        let iso = build(&scene);
        let opts = options(40, 30, "single");
        let default = camera_for(&scene, None, 40, 30);
        let c = compare(&scene, &default, &render(&iso, &scene, &default, &opts));
        assert!(
            c.reference_hits > 50,
            "{name}: the default camera sees the surface"
        );
        check(&format!("{name}, default camera"), &c);
        for k in 0..2 {
            let spec = random_camera(&mut rng, &scene);
            let cam = camera_for(&scene, Some(&spec), 40, 30);
            check(
                &format!("{name}, camera {k}"),
                &compare(&scene, &cam, &render(&iso, &scene, &cam, &opts)),
            );
        }
    }
}

#[test]
fn random_csg_scenes_match_exact_intersections() {
    let mut rng = Rng::new(2024);
    let mut checked = 0;
    for k in 0..24 {
        let text = random_scene_toml(&mut rng);
        let scene = parse(&text);
        let iso = build(&scene);
        let spec = random_camera(&mut rng, &scene);
        let cam = camera_for(&scene, Some(&spec), 40, 30);
        let c = compare(
            &scene,
            &cam,
            &render(&iso, &scene, &cam, &options(40, 30, "single")),
        );
        if c.reference_hits < 30 {
            continue;
        }
        checked += 1;
        check(&format!("random scene {k}:\n{text}"), &c);
    }
    assert!(
        checked >= 12,
        "only {checked} random scenes showed a surface"
    );
}

/// Fixed sampling at 10 samples per cell misses parts of a sheet thinner than a voxel (the
/// thesis's method's known failure); pinned so that a change in either direction shows.
#[test]
fn thin_sheet_is_partly_missed_by_fixed_sampling() {
    let scene = builtin("thin-sheet");
    let iso = build(&scene);
    let cam = camera_for(&scene, None, 40, 30);
    let fixed = RenderOptions {
        settings: SampleSettings::new(10, Refine::Bisect),
        ..options(40, 30, "single")
    };
    let c = compare(&scene, &cam, &render(&iso, &scene, &cam, &fixed));
    eprintln!("thin-sheet: {c:?}");
    assert!(c.reference_hits > 200);
    assert!(
        c.mismatched as f64 > 0.05 * c.reference_hits as f64,
        "fixed sampling was expected to miss parts of the sheet: {c:?}"
    );
}

/// A 33×33 camera looking along `dir` at the centre of the 64³ grid.
fn axis_camera(scene: &Scene, dir: DVec3, up: DVec3) -> Camera {
    // 117.3 rather than a round distance: at 120 a whole row of rays meets the box's edges
    // exactly, where hit or miss is a tie of the closed solid's boundary.
    let spec = CameraSpec {
        eye: DVec3::splat(32.0) - dir * 117.3,
        target: DVec3::splat(32.0),
        up,
        fov_y: 40.0,
    };
    camera_for(scene, Some(&spec), 33, 33)
}

/// Cameras looking exactly along the axes through the grid centre: many rays run along grid
/// and split planes, and the middle one has two zero direction components.
#[test]
fn axis_aligned_views_match_exact_intersections() {
    for name in [
        "sphere",
        "box-minus-sphere",
        "drilled-blocks",
        "sphere-minus-cylinders",
    ] {
        let scene = builtin(name);
        let iso = build(&scene);
        for (dir, up) in [
            (DVec3::X, DVec3::Y),
            (DVec3::NEG_Y, DVec3::Z),
            (DVec3::Z, DVec3::Y),
            (DVec3::NEG_X, DVec3::Y),
        ] {
            let cam = axis_camera(&scene, dir, up);
            for v in ["single", "packet", "hybrid"] {
                let c = compare(
                    &scene,
                    &cam,
                    &render(&iso, &scene, &cam, &options(33, 33, v)),
                );
                check(&format!("{name} along {dir} with {v}"), &c);
            }
        }
    }
}

/// The float64 reference (`isocast::reference`) holds to the same bounds as the renderer
/// against the analytic answers: it solves the same sampled field, so it differs from them
/// only by the grid's discretisation.
#[test]
fn float64_reference_matches_exact_intersections() {
    let as_frame = |r: isocast::reference::RefFrame| isocast::render::Frame {
        width: r.width,
        height: r.height,
        depth: r.depth.iter().map(|&d| d as f32).collect(),
        normals: r.normals.iter().map(|n| n.as_vec3().to_array()).collect(),
        time: vec![],
        rgb: vec![],
        hits: 0,
        render_ms: 0.0,
        counters: Default::default(),
    };
    let mut rng = Rng::new(31);
    for name in SCENES {
        let scene = builtin(name);
        let cam = camera_for(&scene, None, 40, 30);
        let frame = as_frame(isocast::reference::render(&scene, &cam));
        check(
            &format!("{name}, float64 reference"),
            &compare(&scene, &cam, &frame),
        );
    }
    for k in 0..8 {
        let text = random_scene_toml(&mut rng);
        let scene = parse(&text);
        let spec = random_camera(&mut rng, &scene);
        let cam = camera_for(&scene, Some(&spec), 40, 30);
        let frame = as_frame(isocast::reference::render(&scene, &cam));
        check(
            &format!("random scene {k}, float64 reference:\n{text}"),
            &compare(&scene, &cam, &frame),
        );
    }
}
