//! The macrocell grid against `linear`, ray by ray and packet by packet through `Accel`, on rays
//! made to find the grid walks' edge cases: rays through lattice corners and edges and lying in
//! lattice planes, zero, `-0.0` and subnormal direction components, rays that start inside the
//! box or in empty space, far and grazing rays, wide and mixed-sign packets.

mod support;

use glam::Vec3;
use isocast::accel::grid::MacroGrid;
use isocast::accel::{Accel, AccelOptions, Isosurface, Scratch};
use isocast::ray::{GridRay, Hit, RayPacket, clip_box};
use isocast::sample::{Refine, SampleSettings};
use isocast::scene::Scene;
use isocast::simd::LANES;
use support::*;

type Bits = Option<(u32, u32, bool)>;

fn bits(h: Option<Hit>) -> Bits {
    h.map(|h| (h.t.to_bits(), h.cell, h.entered_inside))
}

/// A scene's cells with `linear` and the grid at `leaf` cells.
struct Pair {
    linear: Isosurface,
    grid: Box<dyn Accel>,
    /// Lattice planes: origin and macrocell edge, in grid units.
    origin: Vec3,
    size: f32,
    dims: [u32; 3],
    max: Vec3,
}

fn pair(scene: &Scene, leaf: u32) -> Pair {
    let linear = build_accel(scene, isocast::accel::find("linear").unwrap(), leaf);
    let info = isocast::accel::find("grid").unwrap();
    let grid = (info.build)(&linear.cells, &AccelOptions { leaf_cells: leaf }).unwrap();
    grid.validate(&linear.cells).expect("valid grid");
    let mg = MacroGrid::build(&linear.cells, leaf);
    Pair {
        origin: mg.origin,
        size: mg.size,
        dims: mg.lattice.dims.to_array(),
        max: linear.cells.grid.grid_max().as_vec3(),
        linear,
        grid,
    }
}

/// The renderer's range: the ray clipped to the grid box from `t = 0`; `None` where it misses.
fn range(max: Vec3, r: &GridRay) -> Option<(f32, f32)> {
    let (enter, exit, _) = clip_box(r.origin, r.dir, Vec3::ZERO, max)?;
    let t0 = enter.max(0.0);
    (t0 <= exit).then_some((t0, exit))
}

/// Checks single rays and the packet of `rays` (with ranges `t`) on the grid against `linear`
/// traced one ray at a time; returns how many lanes hit.
fn check(p: &Pair, label: &str, rays: &[GridRay; LANES], t: [Option<(f32, f32)>; LANES]) -> usize {
    let mut scratch = Scratch::default();
    let mut hits = 0;
    for settings in [
        SampleSettings::new(4, Refine::Bisect),
        SampleSettings::new(10, Refine::Exact),
    ] {
        let lq = p.linear.query(&settings);
        let want: [Bits; LANES] = std::array::from_fn(|l| {
            t[l].and_then(|(a, b)| bits(p.linear.accel.trace(lq, &rays[l], a, b, &mut scratch)))
        });
        hits += want.iter().flatten().count();
        for (l, r) in rays.iter().enumerate() {
            if let Some((a, b)) = t[l] {
                let got = bits(p.grid.trace(lq, r, a, b, &mut scratch));
                assert_eq!(got, want[l], "{label}: single lane {l} {r:?} on [{a}, {b}]");
            }
        }
        let (mut t0, mut t1, mut valid) = ([0.0; LANES], [0.0; LANES], 0);
        for l in 0..LANES {
            if let Some((a, b)) = t[l] {
                (t0[l], t1[l], valid) = (a, b, valid | 1 << l);
            }
        }
        let packet = RayPacket::with_ranges(rays, t0, t1, valid);
        // A packet makes subnormal direction components zero, as `GridRay::new` does, so its
        // lanes are held to `linear` on its own rays.
        let want: [Bits; LANES] = std::array::from_fn(|l| {
            let r = packet.lane(l);
            t[l].and_then(|(a, b)| bits(p.linear.accel.trace(lq, &r, a, b, &mut scratch)))
        });
        for single_at in [0, 3] {
            let got = p
                .grid
                .trace_packet(lq, &packet, single_at, &mut scratch)
                .hits();
            for l in 0..LANES {
                if valid & 1 << l != 0 {
                    assert_eq!(
                        bits(got[l]),
                        want[l],
                        "{label}: packet (single at {single_at}) lane {l} {:?} on [{}, {}]",
                        rays[l],
                        t0[l],
                        t1[l]
                    );
                }
            }
        }
    }
    hits
}

fn ranges(p: &Pair, rays: &[GridRay; LANES]) -> [Option<(f32, f32)>; LANES] {
    std::array::from_fn(|l| range(p.max, &rays[l]))
}

/// Sparse scenes: small solids far apart in a 64³ grid (long empty stretches to leap), one
/// flat enough that the lattice is one macrocell deep, at cell 1 and 4.
fn scenes() -> Vec<Scene> {
    let two = |cell: u32| {
        parse(&format!(
            "csg = \"a | b | c\"\n[grid]\ndims = [64, 64, 64]\ncell = {cell}\n[fields]\n\
             a = {{ sphere = {{ center = [9, 10, 11], radius = 5.5 }} }}\n\
             b = {{ sphere = {{ center = [52, 50, 49], radius = 7 }} }}\n\
             c = {{ box = {{ min = [40, 8, 30], max = [47, 15, 35] }} }}\n"
        ))
    };
    let flat = parse(
        "[grid]\ndims = [64, 64, 9]\ncell = 4\n[fields]\n\
         a = { box = { min = [10, 12, 3], max = [50, 40, 5] } }\n",
    );
    vec![two(1), two(4), flat]
}

/// A lattice point near the cells: a macrocell corner, or the middle of an edge or face.
fn lattice_point(p: &Pair, rng: &mut Rng, k: usize) -> Vec3 {
    let mut at = Vec3::ZERO;
    for a in 0..3 {
        let i = rng.below(p.dims[a] as usize + 1) as f32;
        at[a] = p.origin[a] + i * p.size;
        if a < k % 3 {
            at[a] += p.size * 0.5;
        }
    }
    at.min(p.max)
}

fn dir_with_zeros(rng: &mut Rng) -> Vec3 {
    let mut d = rng.unit().as_vec3();
    match rng.below(6) {
        0 => d[rng.below(3)] = 0.0,
        1 => d[rng.below(3)] = -0.0,
        2 => {
            let a = rng.below(3);
            d[a] = 0.0;
            d[(a + 1) % 3] = -0.0;
        }
        3 => d[rng.below(3)] = [1e-40, -1e-40, 1e-39, -3e-39][rng.below(4)],
        _ => {}
    }
    d
}

#[test]
fn rays_through_lattice_corners_edges_and_planes_agree_with_linear() {
    let mut rng = Rng::new(41);
    let mut hits = 0;
    for scene in scenes() {
        for leaf in [1, 4, 9, 100_000] {
            let p = pair(&scene, leaf);
            for k in 0..150 {
                let at = lattice_point(&p, &mut rng, k);
                let rays: [GridRay; LANES] = std::array::from_fn(|_| {
                    let dir = dir_with_zeros(&mut rng);
                    GridRay {
                        origin: at - dir * rng.range_f32(0.0, 120.0),
                        dir,
                    }
                });
                let label = format!("{} leaf {leaf} corner ray {k}", scene.name);
                hits += check(&p, &label, &rays, ranges(&p, &rays));
            }
        }
    }
    assert!(hits > 500, "the rays hit: {hits}");
}

/// Rays that start inside the box (a camera among the cells, or in empty space between them),
/// and rays whose range starts past their entry (a walk resumed part way).
#[test]
fn rays_starting_inside_and_part_way_agree_with_linear() {
    let mut rng = Rng::new(42);
    let mut hits = 0;
    for scene in scenes() {
        for leaf in [1, 4, 9, 100_000] {
            let p = pair(&scene, leaf);
            for k in 0..150 {
                let eye = if k % 3 == 0 {
                    lattice_point(&p, &mut rng, k)
                } else {
                    rng.in_box(Vec3::ZERO, p.max)
                };
                let rays: [GridRay; LANES] = std::array::from_fn(|_| GridRay {
                    origin: eye,
                    dir: dir_with_zeros(&mut rng),
                });
                let mut t = ranges(&p, &rays);
                for r in t.iter_mut().flatten() {
                    if rng.below(3) == 0 {
                        r.0 = rng.range_f32(r.0, r.1);
                    }
                }
                let label = format!("{} leaf {leaf} inside ray {k}", scene.name);
                hits += check(&p, &label, &rays, t);
            }
        }
    }
    assert!(hits > 500, "the rays hit: {hits}");
}

/// Packets from one eye whose lanes diverge widely (up to a half-space: big rectangles, lanes
/// of mixed signs), from far eyes (large coordinates), and lanes of unrelated rays.
#[test]
fn wide_far_and_scattered_packets_agree_with_linear() {
    let mut rng = Rng::new(43);
    let mut hits = 0;
    for scene in scenes() {
        for leaf in [1, 4, 9, 100_000] {
            let p = pair(&scene, leaf);
            let centre = p.max * 0.5;
            for k in 0..120 {
                let rays: [GridRay; LANES] = match k % 3 {
                    0 => {
                        let dist = [80.0, 1e3, 1e5, 3e6][rng.below(4)];
                        let eye = centre + rng.unit().as_vec3() * dist;
                        let fwd = (centre - eye).normalize();
                        let spread = [0.01, 0.3, 1.0, 3.0][rng.below(4)] * 60.0 / dist;
                        std::array::from_fn(|_| GridRay {
                            origin: eye,
                            dir: (fwd + rng.unit().as_vec3() * spread).normalize(),
                        })
                    }
                    1 => {
                        let eye = centre + rng.unit().as_vec3() * rng.range_f32(0.0, 90.0);
                        std::array::from_fn(|_| GridRay {
                            origin: eye,
                            dir: dir_with_zeros(&mut rng),
                        })
                    }
                    _ => std::array::from_fn(|_| {
                        let at = rng.in_box(Vec3::ZERO, p.max);
                        let dir = dir_with_zeros(&mut rng);
                        GridRay {
                            origin: at - dir * rng.range_f32(0.0, 100.0),
                            dir,
                        }
                    }),
                };
                let label = format!("{} leaf {leaf} packet {k}", scene.name);
                hits += check(&p, &label, &rays, ranges(&p, &rays));
            }
        }
    }
    assert!(hits > 500, "the rays hit: {hits}");
}

/// Long grazing rays: eyes far off along a lattice plane or a box face, the rays nearly in it.
#[test]
fn far_grazing_rays_agree_with_linear() {
    let mut rng = Rng::new(44);
    let mut hits = 0;
    for scene in scenes() {
        for leaf in [1, 4, 9, 100_000] {
            let p = pair(&scene, leaf);
            for k in 0..120 {
                let target = lattice_point(&p, &mut rng, k);
                let a = rng.below(3);
                let dist = [100.0, 1e4, 1e6, 1e8][rng.below(4)];
                let mut back = rng.unit().as_vec3();
                back[a] = 0.0;
                let back = back.normalize();
                let rays: [GridRay; LANES] = std::array::from_fn(|_| {
                    let mut tilt = Vec3::ZERO;
                    tilt[a] = rng.range_f32(-1.0, 1.0) * [0.0, 1e-7, 1e-4, 1e-2][rng.below(4)];
                    let dir = (-back + tilt).normalize();
                    let jitter = rng.in_box(Vec3::splat(-1.0), Vec3::ONE) * p.size * 0.5;
                    let mut origin = target + back * dist;
                    origin[(a + 1) % 3] += jitter[(a + 1) % 3];
                    GridRay { origin, dir }
                });
                let label = format!("{} leaf {leaf} grazing ray {k} ({dist})", scene.name);
                hits += check(&p, &label, &rays, ranges(&p, &rays));
            }
        }
    }
    assert!(hits > 200, "the rays hit: {hits}");
}

/// A small subnormal direction component has an infinite inverse, and where the origin lies on a
/// face of the cells' box, `0 · ∞` is NaN: `clip_box` (so `linear`) passes over it and keeps
/// the cells, so the grid's DDA must too when handed such a ray as it is (it clipped its range
/// to the box by `clip_range`, whose min of NaN emptied it). Packets make such components
/// zero, and are held to `linear` on those rays.
#[test]
fn subnormal_components_with_the_origin_on_a_face_agree_with_linear() {
    let mut rng = Rng::new(7);
    // The solid outside a ball: cells out to the grid's faces, inside at them.
    let scene = parse(
        "csg = \"!a\"\n[grid]\ndims = [64, 64, 64]\ncell = 1\n[fields]\n\
         a = { sphere = { center = [32, 32, 32], radius = 10 } }\n",
    );
    for leaf in [1, 4, 100_000] {
        let p = pair(&scene, leaf);
        let b = p.grid.bounds();
        let mut hits = 0;
        for k in 0..100 {
            let a = rng.below(3);
            let mut origin = rng.in_box(b[0], b[1]);
            origin[a] = b[rng.below(2)][a];
            let rays: [GridRay; LANES] = std::array::from_fn(|l| {
                let mut dir = rng.unit().as_vec3();
                dir[a] = [1e-40, -1e-40, -2e-39, 0.0][(l + k) % 4];
                GridRay { origin, dir }
            });
            let label = format!("leaf {leaf} face ray {k} on axis {a}");
            hits += check(&p, &label, &rays, ranges(&p, &rays));
        }
        assert!(hits > 500, "leaf {leaf}: the rays hit: {hits}");
    }
}

/// Rays with a NaN origin or direction (the trait is public; nothing in the renderer makes
/// them) end, single and in packets, over a bounded range and over the whole line. The DDA
/// went round for ever where every axis it moves on had a NaN origin and the range had no end:
/// its crossing times are all NaN, the nearest is then the infinite exit of an axis it does
/// not move on, and no axis steps.
#[test]
fn rays_with_nan_end() {
    let (send, recv) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let scene = &scenes()[1];
        for leaf in [1, 4] {
            let p = pair(scene, leaf);
            let settings = SampleSettings::new(4, Refine::Bisect);
            let q = p.linear.query(&settings);
            let mut s = Scratch::default();
            let nan = f32::NAN;
            let ray = |origin: [f32; 3], dir: [f32; 3]| GridRay {
                origin: Vec3::from_array(origin),
                dir: Vec3::from_array(dir),
            };
            let rays = [
                ray([nan, 10.0, 11.0], [1.0, 0.0, 0.0]),
                ray([nan, nan, 11.0], [0.6, -0.8, 0.0]),
                ray([nan; 3], [0.6, 0.0, -0.8]),
                ray([nan; 3], [0.48, 0.6, 0.64]),
                ray([1.0, 10.0, 11.0], [nan, 0.0, 0.0]),
                ray([1.0, 10.0, 11.0], [nan; 3]),
                ray([1.0, 10.0, 11.0], [1.0, nan, 0.0]),
                ray([1.0, nan, 11.0], [0.0, 1.0, 0.0]),
            ];
            let inf = f32::INFINITY;
            for (a, b) in [(0.0, 50.0), (-inf, inf), (0.0, inf)] {
                for r in &rays {
                    p.grid.trace(q, r, a, b, &mut s);
                }
                let mixed = RayPacket::with_ranges(&rays, [a; LANES], [b; LANES], 255);
                let same = RayPacket::with_ranges(&[rays[3]; LANES], [a; LANES], [b; LANES], 255);
                for single_at in [0, 3] {
                    p.grid.trace_packet(q, &mixed, single_at, &mut s);
                    p.grid.trace_packet(q, &same, single_at, &mut s);
                }
            }
        }
        send.send(()).unwrap();
    });
    recv.recv_timeout(std::time::Duration::from_secs(20))
        .expect("every walk ends");
}

/// Each macrocell's distance is the chessboard distance to the nearest occupied macrocell
/// (capped at 255), found here by brute force: `validate` checks the distances against the
/// builder's own sweeps, so it cannot see a wrong sweep, and a distance too large leaps over
/// cells.
#[test]
fn empty_distances_are_chessboard_distances() {
    for scene in scenes() {
        for leaf in [1, 4, 9] {
            let cells = isocast::cells::CellGrid::build(&scene);
            let g = MacroGrid::build(&cells, leaf);
            let d = g.lattice.dims.as_ivec3();
            let at = |m: usize| {
                let m = m as i32;
                glam::IVec3::new(m % d.x, m / d.x % d.y, m / (d.x * d.y))
            };
            let occupied: Vec<_> = (0..g.lattice.len())
                .filter(|&m| g.start[m + 1] > g.start[m])
                .map(at)
                .collect();
            for m in 0..g.lattice.len() {
                let want = occupied
                    .iter()
                    .map(|&o| (o - at(m)).abs().max_element())
                    .min()
                    .map_or(255, |x| x.min(255) as u8);
                assert_eq!(g.empty[m], want, "{} leaf {leaf} macrocell {m}", scene.name);
            }
        }
    }
}
