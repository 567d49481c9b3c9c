//! Where methods fail, pinned against the float64 reference (`isocast::reference`): for each
//! failure case, what each refine method gets right and what it is known to miss, so that a
//! change in either direction shows. `exact` must miss nothing and hit nothing false, with
//! p99.9 depth error at most 1e-3 voxel; the fixed-step methods are pinned where they break
//! (a sheet thinner than a step, grazing rays, two crossings in one voxel).

mod support;

use glam::DVec3;
use isocast::accuracy::{Errors, compare};
use isocast::ray::Camera;
use isocast::reference;
use isocast::sample::{Refine, SampleSettings};
use isocast::scene::{CameraSpec, Scene};
use support::*;

fn errors(scene: &Scene, camera: &Camera, refine: Refine, samples: u32, traversal: &str) -> Errors {
    let iso = build(scene);
    let mut opts = options(camera.width, camera.height, traversal);
    opts.settings = SampleSettings::new(samples, refine);
    let frame = render(&iso, scene, camera, &opts);
    let truth = reference::render(scene, camera);
    compare(&frame, &truth, camera, &scene.grid.frame)
}

fn assert_exact(label: &str, e: &Errors) {
    eprintln!("{label}: {e:?}");
    assert_eq!(e.missed, 0, "{label}: exact missed reference hits: {e:?}");
    assert_eq!(
        e.false_hits, 0,
        "{label}: exact hit where the reference misses: {e:?}"
    );
    assert!(
        e.depth_p999 <= 1e-3,
        "{label}: exact p99.9 depth error {} voxels",
        e.depth_p999
    );
}

fn look(eye: [f64; 3], target: [f64; 3], fov: f64) -> CameraSpec {
    CameraSpec {
        eye: DVec3::from_array(eye),
        target: DVec3::from_array(target),
        up: if eye[0] == target[0] && eye[2] == target[2] {
            DVec3::Z
        } else {
            DVec3::Y
        },
        fov_y: fov,
    }
}

/// A sphere of `radius` around `center` on a `dims`³ grid.
fn ball(dims: u32, center: [f64; 3], radius: f64) -> Scene {
    let [x, y, z] = center;
    parse(&format!(
        "[grid]\ndims = [{dims}, {dims}, {dims}]\n[fields]\n\
         ball = {{ sphere = {{ center = [{x}, {y}, {z}], radius = {radius} }} }}\n"
    ))
}

/// The CSG expression `csg` over `fields` (the lines of the `[fields]` table) on a 32³ grid.
fn csg_on_32(csg: &str, fields: &str) -> Scene {
    parse(&format!(
        "csg = \"{csg}\"\n[grid]\ndims = [32, 32, 32]\n[fields]\n{fields}"
    ))
}

/// The failure cases: a scene and a camera each.
fn failure_cases() -> Vec<(&'static str, Scene, CameraSpec)> {
    let sphere = builtin("sphere");
    let one_cell = ball(5, [2.1, 1.9, 2.2], 1.3);
    let empty = ball(32, [80.0, 80.0, 80.0], 5.0);
    // Faces exactly on grid planes: node values are exactly 0 there.
    let on_nodes = csg_on_32(
        "block - wall",
        r#"
block = { box = { min = [8, 8, 8], max = [24, 24, 24] } }
wall = { plane = { point = [16, 0, 0], normal = [-1, 0, 0] } }
"#,
    );
    // Two thin rods whose sampled fields dip below zero for a stretch shorter than a voxel:
    // rays across them cross the surface twice inside one voxel.
    let rods = csg_on_32(
        "a | b",
        r#"
a = { cylinder = { center = [16.0, 16.0, 16], axis = [0, 0, 1], radius = 0.62 } }
b = { cylinder = { center = [10.5, 21.0, 16], axis = [0, 0, 1], radius = 0.75 } }
"#,
    );
    let along_z = builtin("sphere-minus-cylinders");
    let eye_in_grid = builtin("box-minus-sphere");
    // One case a line: name, scene, camera (eye, target, vertical field of view).
    #[rustfmt::skip]
    let cases = vec![
        ("thin-sheet", builtin("thin-sheet"), look([80.0, 70.0, 120.0], [32.0, 32.0, 32.0], 40.0)),
        // The limb of the sphere, close up: rays graze the surface.
        ("grazing", sphere.clone(), look([32.0, 52.2, 140.0], [32.0, 52.2, 32.0], 3.0)),
        ("rods", rods, look([16.0, 16.0, 80.0], [16.0, 16.0, 16.0], 30.0)),
        ("thin-plate", thin_plate(), look([70.0, 20.0, 22.0], [18.0, 16.0, 16.0], 30.0)),
        ("along-x", sphere.clone(), look([-60.0, 32.0, 32.0], [32.0, 32.0, 32.0], 40.0)),
        ("along-z", along_z, look([32.0, 32.0, -70.0], [32.0, 32.0, 32.0], 40.0)),
        ("eye-in-grid", eye_in_grid, look([6.0, 7.0, 5.0], [32.0, 32.0, 32.0], 60.0)),
        ("eye-in-solid", sphere, look([30.0, 33.0, 31.0], [0.0, 32.0, 32.0], 60.0)),
        ("on-nodes", on_nodes, look([-20.0, 40.0, 60.0], [16.0, 16.0, 16.0], 40.0)),
        ("one-cell", one_cell, look([9.0, 7.0, 11.0], [2.0, 2.0, 2.0], 40.0)),
        ("no-cells", empty, look([16.0, 16.0, 80.0], [16.0, 16.0, 16.0], 60.0)),
    ];
    cases
}

/// A plate 0.2 voxel thick around the node plane x = 18, mid-cell: the sampled field is negative only
/// on that plane's nodes, so rays along x are inside for a fifth of a voxel.
fn thin_plate() -> Scene {
    parse(
        r#"
[grid]
dims = [32, 32, 32]
[fields]
plate = { box = { min = [17.9, 6, 6], max = [18.1, 26, 26] } }
"#,
    )
}

#[test]
fn exact_misses_nothing_on_the_failure_cases() {
    for (name, scene, spec) in failure_cases() {
        let cam = camera_for(&scene, Some(&spec), 48, 36);
        for v in ["single", "packet"] {
            assert_exact(
                &format!("{name} ({v})"),
                &errors(&scene, &cam, Refine::Exact, 10, v),
            );
        }
    }
}

#[test]
fn exact_misses_nothing_on_builtin_and_random_scenes() {
    let mut rng = Rng::new(99);
    for b in isocast::scene::BUILTIN {
        let scene = builtin(b.name);
        let cam = camera_for(&scene, None, 48, 36);
        assert_exact(b.name, &errors(&scene, &cam, Refine::Exact, 10, "packet"));
        let spec = random_camera(&mut rng, &scene);
        let cam = camera_for(&scene, Some(&spec), 40, 30);
        assert_exact(
            &format!("{} from a random camera", b.name),
            &errors(&scene, &cam, Refine::Exact, 10, "single"),
        );
    }
    for k in 0..10 {
        let text = random_scene_toml(&mut rng);
        let scene = parse(&text);
        let spec = random_camera(&mut rng, &scene);
        let cam = camera_for(&scene, Some(&spec), 40, 30);
        assert_exact(
            &format!("random scene {k}:\n{text}"),
            &errors(&scene, &cam, Refine::Exact, 10, "packet"),
        );
    }
}

#[test]
fn every_method_is_right_where_the_field_is_easy() {
    // Smooth surfaces seen head on: every method finds every hit, with small depth errors.
    let scene = builtin("sphere");
    let cam = camera_for(&scene, None, 48, 36);
    for r in isocast::sample::REFINE {
        let e = errors(&scene, &cam, r.refine, 10, "packet");
        eprintln!("{}: {e:?}", r.name);
        assert!(e.missed + e.false_hits <= 4, "{}: {e:?}", r.name);
        // `none` is off by up to a step (4 voxels over 9 samples, along the ray).
        let bound = if r.refine == Refine::None { 0.8 } else { 2e-3 };
        assert!(
            e.depth_p99 <= bound,
            "{}: p99 depth {}",
            r.name,
            e.depth_p99
        );
    }
}

#[test]
fn fixed_steps_miss_what_exact_and_adaptive_find() {
    // The sheet and the plate are thinner than a step of 10 samples per cell. Fixed steps miss part of them, whatever the refinement;
    // the adaptive search, whose smallest step is 1/32 voxel, misses only a rim, and exact
    // misses nothing (tested above).
    let cases = failure_cases();
    for name in ["thin-sheet", "thin-plate"] {
        let (_, scene, spec) = cases.iter().find(|c| c.0 == name).expect("case");
        let cam = camera_for(scene, Some(spec), 48, 36);
        for r in [
            Refine::None,
            Refine::Bisect,
            Refine::Secant,
            Refine::Neubauer,
        ] {
            let e = errors(scene, &cam, r, 10, "packet");
            eprintln!("{name} {}: {e:?}", r.name());
            assert!(
                e.reference_hits > 100,
                "{name}: the camera sees the surface"
            );
            assert!(
                e.missed_fraction() > 0.05,
                "{name} {}: fixed steps were expected to miss parts: {e:?}",
                r.name()
            );
            assert_eq!(e.false_hits, 0, "{name} {}: {e:?}", r.name());
        }
        // The adaptive search can still step over the plate's rim, where the inside is
        // thinner than its smallest step: pinned at a few pixels there.
        let e = errors(scene, &cam, Refine::Adaptive, 10, "packet");
        eprintln!("{name} adaptive: {e:?}");
        assert_eq!(e.false_hits, 0, "{name} adaptive: {e:?}");
        assert!(
            e.missed_fraction() <= 0.02,
            "{name} adaptive missed too much: {e:?}"
        );
    }
}

#[test]
fn reference_saddle_voxel_has_two_crossings() {
    // Checked in the library's unit tests on the cubic; here through a whole ray: a raw
    // volume of one voxel whose nodes form a saddle, with a ray along the diagonal.
    let dir = tmp("saddle");
    let e = 1e-3f32;
    let vals: [f32; 8] = [1.0, -1.0, -1.0, 1.0, 1.0, -1.0, -1.0, 1.0].map(|v| v - e);
    let bytes: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(dir.join("saddle.raw"), bytes).expect("writes");
    let text = r#"
[fields]
s = { file = "saddle.raw", dims = [2, 2, 2], type = "f32" }
"#;
    std::fs::write(dir.join("saddle.toml"), text).expect("writes");
    let scene = Scene::load(
        dir.join("saddle.toml").to_str().expect("utf-8 path"),
        &Default::default(),
    )
    .expect("loads");
    let ray = isocast::ray::Ray {
        origin: DVec3::new(-1.0, -1.0, 0.5),
        dir: DVec3::new(1.0, 1.0, 0.0).normalize(),
    };
    let hit = reference::first_hit(&scene, &ray).expect("the dip below zero is found");
    // Along u = v = s the field is c0 ((1 - s)² + s²) + 2 c1 s (1 - s), c0 = 1 - e and
    // c1 = -1 - e (as stored, in f32): inside between the roots of A s² - A s + c0, A = 2 (c0 - c1),
    // close to 1/2 ± sqrt(e) / 2.
    let (c0, c1) = (vals[0] as f64, vals[1] as f64);
    let a = 2.0 * (c0 - c1);
    let s = 0.5 - (a * a - 4.0 * a * c0).sqrt() / (2.0 * a);
    let want = (s + 1.0) * 2f64.sqrt();
    assert!((hit.t - want).abs() < 1e-9, "{} vs {want}", hit.t);
    // The fast exact search sees it too; 10 fixed samples per cell step over it.
    let iso = build(&scene);
    let cam_spec = CameraSpec {
        eye: ray.origin,
        target: ray.origin + ray.dir,
        up: DVec3::Z,
        fov_y: 1e-3,
    };
    let cam = Camera::new(&cam_spec, 1, 1);
    for (refine, hits) in [(Refine::Exact, true), (Refine::Secant, false)] {
        let mut opts = options(1, 1, "single");
        opts.settings.refine = refine;
        let f = render(&iso, &scene, &cam, &opts);
        assert_eq!(f.depth[0].is_finite(), hits, "{}", refine.name());
        if hits {
            assert!((f.depth[0] as f64 - want).abs() < 1e-4, "{}", f.depth[0]);
        }
    }
}
