//! Every structure with every traversal mode agrees with the brute-force `linear` list traced
//! one ray at a time, hit for hit, on the built-in scenes and on seeded random scenes and
//! cameras, at several leaf sizes.

mod support;

use glam::Vec3;
use isocast::accel::{ACCELS, Isosurface};
use isocast::ray::{Camera, GridRay, RayPacket, clip_box};
use isocast::render::Frame;
use isocast::scene::Scene;
use isocast::simd::LANES;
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

/// The same hits: by the tie rule every structure and mode picks the same cell, and the samplers
/// agree bit for bit, so depth and normal are the same to the bit.
fn agree(label: &str, a: &Frame, b: &Frame) {
    for (i, (da, db)) in a.depth.iter().zip(&b.depth).enumerate() {
        assert_eq!(
            da.to_bits(),
            db.to_bits(),
            "{label}: pixel {i} (x {}, y {}) depth {da} vs {db}",
            i as u32 % a.width,
            i as u32 / a.width
        );
        assert_eq!(
            a.normals[i],
            b.normals[i],
            "{label}: pixel {i} (x {}, y {}) normal",
            i as u32 % a.width,
            i as u32 / a.width
        );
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

/// Every structure with every traversal gives packet `p` (of `rays`) the hits `linear` gives
/// it traced one ray at a time: `t`, cell and entry flag, to the bit. Returns how many lanes hit.
fn packet_agrees(
    label: &str,
    isos: &[(&str, Isosurface)],
    p: &RayPacket,
    settings: &isocast::sample::SampleSettings,
    rays: &[GridRay],
) -> usize {
    let mut scratch = isocast::accel::Scratch::default();
    let linear = &isos.iter().find(|(n, _)| *n == "linear").unwrap().1;
    let single = isocast::traverse::find("single").unwrap().trace;
    let want = single(&*linear.accel, linear.query(settings), p, &mut scratch).hits();
    let bits = |h: Option<isocast::ray::Hit>| h.map(|h| (h.t.to_bits(), h.cell, h.entered_inside));
    for (accel, iso) in isos {
        for t in TRAVERSALS {
            let got = (t.trace)(&*iso.accel, iso.query(settings), p, &mut scratch).hits();
            for (l, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(
                    bits(*g),
                    bits(*w),
                    "{label} lane {l} {accel} {}: {:?}",
                    t.name,
                    rays[l]
                );
            }
        }
    }
    want.iter().flatten().count()
}

/// Rays aimed exactly at cell corners and edge midpoints (where up to eight cells meet and a
/// ray enters several at one `t`), and rays lying in cell faces: every structure and mode picks
/// the cell the rule picks, so `t`, cell and entry flag equal `linear`'s, traced one at a time,
/// to the bit.
#[test]
fn ties_at_cell_corners_and_faces_go_by_the_rule() {
    use isocast::sample::{Refine, SampleSettings};
    let mut rng = Rng::new(5);
    let mut ties = 0;
    for name in [
        "box-minus-sphere",
        "drilled-blocks",
        "sphere-minus-cylinders",
    ] {
        let scene = builtin(name);
        for leaf in [1, 4] {
            let isos = every_accel(&scene, leaf);
            let cells = &isos[0].1.cells;
            let max = cells.grid.grid_max().as_vec3();
            let cell = cells.grid.cell as f32;
            for k in 0..300 {
                // A point on the cell lattice near the surface: a stored cell's corner, or the
                // middle of one of its edges, or of one of its faces.
                let c = rng.below(cells.len());
                let mut at = cells.lo[c];
                for a in 0..(k % 3) {
                    at[a] += cell * 0.5;
                }
                let rays: [GridRay; LANES] = std::array::from_fn(|_| {
                    let dir = rng.unit().as_vec3();
                    // Some rays run along a lattice plane: one component exactly zero.
                    let dir = if rng.below(4) == 0 {
                        let mut d = dir;
                        d[rng.below(3)] = 0.0;
                        d.normalize()
                    } else {
                        dir
                    };
                    GridRay {
                        origin: at - dir * rng.range(20.0, 90.0) as f32,
                        dir,
                    }
                });
                let p = clipped_packet(&rays, max);
                let settings = SampleSettings::new(
                    [4, 10][k % 2],
                    [Refine::Bisect, Refine::Exact, Refine::None][k % 3],
                );
                let label = format!("{name} leaf {leaf} ray {k}");
                ties += packet_agrees(&label, &isos, &p, &settings, &rays);
            }
        }
    }
    assert!(ties > 1000, "the rays hit: {ties}");
}

/// The packet of `rays`, each lane's range its segment of the grid box `[0, max]` from `t = 0`
/// on (clipped as `GridRay::new` makes the ray, as the renderer clips it).
fn clipped_packet(rays: &[GridRay; LANES], max: Vec3) -> RayPacket {
    let (mut t0, mut t1, mut valid) = ([0.0; LANES], [0.0; LANES], 0);
    for (l, r) in rays.iter().enumerate() {
        let r = GridRay::new(r.origin, r.dir);
        if let Some((enter, exit, _)) = clip_box(r.origin, r.dir, Vec3::ZERO, max) {
            (t0[l], t1[l]) = (enter.max(0.0), exit);
            valid |= ((t0[l] <= exit) as u32) << l;
        }
    }
    RayPacket::with_ranges(rays, t0, t1, valid)
}

/// A small subnormal direction component has an infinite inverse, and with the origin on a cell's
/// face `0 · ∞` is NaN, which `clip_box` (so `linear`) passed over and the trees' clips and the
/// 8-lane clip took as an empty range. Rays and packets are now made with such components
/// zero, so every structure and mode sees a ray lying in the face and agrees with `linear` to
/// the bit; the packets hold the zero themselves.
#[test]
fn subnormal_direction_components_are_zero_for_every_structure() {
    use isocast::sample::{Refine, SampleSettings};
    use isocast::simd::arr;
    let tiny = [1e-40f32, -1e-40, 2e-39, -2e-39, f32::from_bits(1), 1.1e-38];
    let mut rng = Rng::new(11);
    let mut hits = 0;
    for name in ["box-minus-sphere", "drilled-blocks", "sphere"] {
        let scene = builtin(name);
        for leaf in [1, 4] {
            let isos = every_accel(&scene, leaf);
            let cells = &isos[0].1.cells;
            let max = cells.grid.grid_max().as_vec3();
            let cell = cells.grid.cell as f32;
            for k in 0..200 {
                // An origin on a face plane of a stored cell, 20 to 90 back from the cell's
                // centre within that plane, and a direction whose component across it is
                // subnormal.
                let c = rng.below(cells.len());
                let a = rng.below(3);
                let face = cells.lo[c][a] + cell * rng.below(2) as f32;
                let target = cells.lo[c] + Vec3::splat(cell * 0.5);
                let rays: [GridRay; LANES] = std::array::from_fn(|l| {
                    let mut dir = rng.unit().as_vec3();
                    dir[a] = 0.0;
                    let dir = dir.normalize();
                    let mut origin = target - dir * rng.range(20.0, 90.0) as f32;
                    origin[a] = face;
                    let mut dir = dir;
                    dir[a] = tiny[(l + k) % tiny.len()];
                    GridRay { origin, dir }
                });
                for r in &rays {
                    let made = GridRay::new(r.origin, r.dir);
                    assert_eq!(made.dir[a], 0.0, "GridRay::new keeps {:?}", r.dir);
                }
                let p = clipped_packet(&rays, max);
                for (l, d) in arr(p.dir[a]).iter().enumerate() {
                    assert_eq!(*d, 0.0, "the packet keeps lane {l}'s {:?}", rays[l].dir);
                    assert_eq!(
                        d.is_sign_negative(),
                        rays[l].dir[a] < 0.0,
                        "lane {l}'s sign"
                    );
                }
                let settings = SampleSettings::new(10, [Refine::Bisect, Refine::Exact][k % 2]);
                let label = format!("{name} leaf {leaf} ray {k}");
                hits += packet_agrees(&label, &isos, &p, &settings, &rays);
            }
        }
    }
    assert!(hits > 500, "the rays hit: {hits}");
}

/// Asking the cache for a leaf's cells ahead of sampling them (done only for large cell
/// sets) reads every cell's records and slots on the way: on or off, every structure and mode
/// gives the same image, on scenes of one and of several fields a cell.
#[test]
fn fetching_cells_ahead_changes_nothing() {
    for name in ["box-minus-sphere", "thin-sheet", "sphere-minus-cylinders"] {
        let scene = builtin(name);
        let cam = camera_for(&scene, None, 48, 40);
        for (accel, mut iso) in every_accel(&scene, 4) {
            assert!(
                !iso.cells.fetch_ahead,
                "{name}: a built-in scene's cells are small"
            );
            for t in TRAVERSALS {
                let o = options(48, 40, t.name);
                let off = render(&iso, &scene, &cam, &o);
                iso.cells.fetch_ahead = true;
                let on = render(&iso, &scene, &cam, &o);
                iso.cells.fetch_ahead = false;
                agree(
                    &format!("{name} {accel} {} fetching ahead", t.name),
                    &off,
                    &on,
                );
            }
        }
    }
}

/// On the OpenVDB dragon (where the data is there), from its framing camera and from close,
/// where its 40,555 small cells fill the frame: every structure with every mode, primary
/// packets from their tiles' entries, agrees with `linear` traced one ray at a time.
#[test]
fn variants_agree_with_linear_on_the_openvdb_dragon() {
    use glam::DVec3;
    use isocast::scene::CameraSpec;
    let d = isocast::scene::data::find("dragon-vdb").expect("a data scene");
    if !has_data(d.file) {
        return;
    }
    let limits = isocast::scene::LoadLimits::default();
    let scene = Scene::load_data(d, &data_dir(), &limits).expect("the data scene loads");
    let isos = every_accel(&scene, 4);
    let grid = &isos[0].1.cells.grid;
    let centre = grid.frame.point_to_world(grid.grid_max() * 0.5);
    let close = CameraSpec {
        eye: centre + DVec3::new(0.0, 0.0, 0.12),
        target: centre,
        up: DVec3::Y,
        fov_y: 40.0,
    };
    for (label, spec) in [("framing", None), ("close", Some(&close))] {
        let cam = camera_for(&scene, spec, 40, 30);
        let want = agree_all(&format!("dragon-vdb {label}"), &scene, &isos, &cam);
        assert!(want.hits > 100, "dragon-vdb {label}: {} hits", want.hits);
    }
}

/// A tile's frustum holds every ray of the tile and rules out what lies a few pixels outside
/// it, and the kd-trees' entry found with it lies below the root for a good share of the tiles
/// that meet the cells (a third to a half on these scenes at this size). That the walks from
/// it find what they find from the root, every test above checks: the renderer starts each
/// primary packet at its tile's entry.
#[test]
fn a_tiles_frustum_holds_its_rays_and_its_entry_is_below_the_root() {
    use isocast::ray::packet::PrimaryRays;
    use isocast::render::{BAND, TILE};
    let mut rng = Rng::new(29);
    let (w, h) = (259u32, 163u32);
    for name in ["sphere", "thin-sheet", "drilled-blocks"] {
        let scene = builtin(name);
        let spec = random_camera(&mut rng, &scene);
        for cam in [
            camera_for(&scene, None, w, h),
            camera_for(&scene, Some(&spec), w, h),
        ] {
            for accel in ["kd", "kd-sah"] {
                let info = isocast::accel::find(accel).expect("registered");
                let iso = build_accel(&scene, info, 4);
                let primary = PrimaryRays::new(&cam, &iso.cells.grid.frame);
                let bounds = iso.accel.bounds();
                let (mut meeting, mut deeper) = (0, 0);
                for y0 in (0..h).step_by(BAND as usize) {
                    for x0 in (0..w).step_by(TILE as usize) {
                        let (x1, y1) = ((x0 + TILE).min(w) - 1, (y0 + BAND).min(h) - 1);
                        let f = primary.frustum([x0, x1], [y0, y1]);
                        let point = |x: u32, y: u32, t: f32| {
                            let (_, o, d) = primary.block(&[x; LANES], &[y; LANES]);
                            let lane0 = |v: [isocast::simd::F8; 3]| {
                                Vec3::from_array(v.map(|c| isocast::simd::arr(c)[0]))
                            };
                            lane0(o) + lane0(d) * t
                        };
                        for y in y0..=y1 {
                            for x in x0..=x1 {
                                for t in [0.5, 10.0, 100.0, 1000.0] {
                                    let p = point(x, y, t);
                                    assert!(f.may_meet([p, p]), "{name} pixel {x},{y} t {t}");
                                }
                            }
                        }
                        // Four pixels left of the tile, or below it, 100 units out: outside.
                        if x0 >= 4 {
                            let p = point(x0 - 4, y0, 100.0);
                            assert!(!f.may_meet([p, p]), "{name} tile {x0},{y0} left");
                        }
                        if y1 + 4 < h {
                            let p = point(x0, y1 + 4, 100.0);
                            assert!(!f.may_meet([p, p]), "{name} tile {x0},{y0} below");
                        }
                        if f.may_meet(bounds) {
                            meeting += 1;
                            deeper += (iso.accel.entry(&f) != 0) as u32;
                        }
                    }
                }
                assert!(
                    meeting > 0 && deeper * 4 > meeting,
                    "{name} {accel}: {deeper} of {meeting} tiles meeting the cells start below the root"
                );
            }
        }
    }
}
