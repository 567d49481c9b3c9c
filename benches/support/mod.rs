//! Seeded fixtures shared by the benches: a built-in scene's `Isosurface`, its camera, the
//! 4×2 packets of primary rays for an image size (`Camera::ray` per pixel, clipped to the grid
//! box and started at `max(enter, 0)` as the renderer does, each at its 16×2 tile's entry), and
//! one cell with eight rays through it for the kernels.
//! Every fixture is a pure function of its arguments, so runs compare like with like.

// Each bench binary compiles this module and uses only part of it.
#![allow(dead_code)]

use glam::{DVec3, Vec3};
use isocast::accel::{AccelInfo, AccelOptions, Isosurface};
use isocast::ray::packet::PrimaryRays;
use isocast::ray::{Camera, GridRay, RayPacket, clip_box};
use isocast::render::{BAND, BLOCK_H, BLOCK_W, TILE};
use isocast::scene::{LoadLimits, Scene};
use isocast::simd::LANES;

#[path = "../../tests/support/rng.rs"]
mod rng;
pub use rng::Rng;

pub fn scene(name: &str) -> Scene {
    Scene::load(name, &LoadLimits::default()).expect("built-in scenes load")
}

pub fn isosurface(scene: &Scene, accel: &AccelInfo) -> Isosurface {
    isocast::build(scene, accel, &AccelOptions::default())
        .expect("built-in scenes build")
        .0
}

/// The scene's own camera, or the one `render` frames the grid with.
pub fn camera(scene: &Scene, size: u32) -> Camera {
    let spec = scene
        .camera
        .clone()
        .unwrap_or_else(|| Camera::framing(&scene.grid, 40.0));
    Camera::new(&spec, size, size)
}

/// The primary rays of a `size`×`size` image in 4×2 blocks, row by row.
pub fn primary_packets(iso: &Isosurface, camera: &Camera) -> Vec<RayPacket> {
    let grid = &iso.cells.grid;
    let max = grid.grid_max().as_vec3();
    let (w, h) = (camera.width, camera.height);
    let primary = PrimaryRays::new(camera, &grid.frame);
    let mut out = vec![];
    for by in (0..h).step_by(BLOCK_H as usize) {
        for bx in (0..w).step_by(BLOCK_W as usize) {
            // The tile's entry, as the renderer finds it once a tile (not timed here).
            let (x0, y0) = (bx / TILE * TILE, by / BAND * BAND);
            let (x1, y1) = ((x0 + TILE).min(w) - 1, (y0 + BAND).min(h) - 1);
            let entry = iso.accel.entry(&primary.frustum([x0, x1], [y0, y1]));
            let mut rays = [GridRay {
                origin: Vec3::ZERO,
                dir: Vec3::X,
            }; LANES];
            let (mut t0, mut t1, mut valid) = ([0.0; LANES], [0.0; LANES], 0);
            for l in 0..LANES {
                let (x, y) = (bx + l as u32 % BLOCK_W, by + l as u32 / BLOCK_W);
                if x >= w || y >= h {
                    continue;
                }
                let g = camera.ray(x, y).to_grid(&grid.frame);
                rays[l] = g;
                let range = clip_box(g.origin, g.dir, Vec3::ZERO, max)
                    .map(|(enter, exit, _)| (enter.max(0.0), exit))
                    .filter(|(start, exit)| start <= exit);
                if let Some((start, exit)) = range {
                    (t0[l], t1[l]) = (start, exit);
                    valid |= 1 << l;
                }
            }
            let mut p = RayPacket::with_ranges(&rays, t0, t1, valid);
            p.entry = entry;
            out.push(p);
        }
    }
    out
}

/// Eight rays through one cell with their segments in it, for the sampling kernels.
pub struct CellRays {
    pub cell: u32,
    pub rays: [GridRay; LANES],
    pub a: [f32; LANES],
    pub b: [f32; LANES],
    pub want: u32,
}

/// The stored cell with the most slots (ties: the first), so the kernels run a real CSG
/// program, and eight rays from one eye outside it aimed at random points inside, as a
/// primary packet would cross it.
pub fn busiest_cell_rays(iso: &Isosurface, seed: u64) -> CellRays {
    let cells = &iso.cells;
    let cell = (0..cells.len() as u32)
        .max_by_key(|&c| (cells.cell_slots(c).len(), std::cmp::Reverse(c)))
        .expect("the scene has stored cells");
    let (lo, hi) = (cells.lo[cell as usize], cells.hi[cell as usize]);
    let mut rng = Rng::new(seed);
    let eye = (lo + hi) * 0.5 + (DVec3::new(0.9, 0.7, 1.3).normalize() * 40.0).as_vec3();
    let rays = std::array::from_fn(|_| {
        let target = rng.in_box(lo, hi);
        GridRay {
            origin: eye,
            dir: (target - eye).normalize(),
        }
    });
    let mut out = CellRays {
        cell,
        rays,
        a: [0.0; LANES],
        b: [0.0; LANES],
        want: 0,
    };
    for (l, r) in rays.iter().enumerate() {
        if let Some((enter, exit, _)) = clip_box(r.origin, r.dir, lo, hi) {
            out.a[l] = enter;
            out.b[l] = exit;
            out.want |= 1 << l;
        }
    }
    out
}
