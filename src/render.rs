//! The frame: primary rays per pixel in 4×2 packets, traced by the chosen traversal mode through
//! the structure, shaded, in 16×2 tiles. Every hit is in a stored cell (but for an eye inside
//! the solid, which sees the surface everywhere), so pixels outside the image rectangle of the
//! cells' box (`Accel::bounds`, `Camera::box_pixels`) keep the background without a ray, and
//! packets whose rays all miss that box end before the walk. A packet's gradient normals and
//! (without shadows) its Phong shading run on lanes, bit for bit the per-pixel versions, which
//! take the rest; with shadows, each light's shadow rays from a packet's hits go as one packet. A band of
//! two image rows (one row of packets) is one task on rayon's threads, which are started once
//! per thread count and kept; the frame's buffers are filled on those threads too (the depth
//! and normal maps, and the packets' times, only where the options keep them), and each band
//! writes its own rows of them. Every pixel depends on nothing but its ray, so the image is bit
//! for bit the same for every thread count.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::accel::{Isosurface, Scratch};
use crate::error::{Error, Result};
use crate::ray::camera::PixelRect;
use crate::ray::packet::{PrimaryRays, clip_box8, non_empty};
use crate::ray::{Camera, GridRay, Hit, Ray, RayPacket, clip_box};
use crate::sample::SampleSettings;
use crate::scene::{Light, Material};
use crate::shade::{
    NormalMethod, Phong, gradient_normals8, normal, smooth_normals8, to_srgb8, to_srgb8_x8,
};
use crate::simd::{F8, LANES, arr, splat};
use crate::stats::Counters;
use crate::traverse::TraversalInfo;

/// Image rows per task: one row of packets. Short tasks let a thread that is done steal
/// what is left when another core is slowed (on a shared host, for milliseconds at a time):
/// with bands of 16 rows, a frame timed band by band once ended with one thread alone on its
/// last band for 2.4 of 35 ms.
pub const BAND: u32 = BLOCK_H;
/// A band is traced in tiles of this many columns.
pub const TILE: u32 = 16;
/// Primary rays go in packets of 4×2 pixels.
pub const BLOCK_W: u32 = 4;
pub const BLOCK_H: u32 = 2;
const _: () = assert!(
    (BLOCK_W * BLOCK_H) as usize == LANES
        && TILE.is_multiple_of(BLOCK_W)
        && BAND.is_multiple_of(BLOCK_H)
);

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ShadeMode {
    /// The Phong model with the scene's lights.
    Phong,
    /// Grey by distance: near is bright (the thesis's depth images).
    Depth,
}

#[derive(Clone)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    /// How rays walk the structure (the structure is the isosurface's).
    pub traversal: &'static TraversalInfo,
    pub settings: SampleSettings,
    pub normals: NormalMethod,
    /// Threads of the frame's pool; 0 for one per core.
    pub threads: usize,
    pub shade: ShadeMode,
    pub shadows: bool,
    /// Linear RGB.
    pub background: Vec3,
    /// Keep the depth map in the frame (`Frame::depth`); without it (and without depth
    /// shading, which reads it) the map is not made.
    pub keep_depth: bool,
    /// Keep the normal map in the frame (`Frame::normals`); without it the map is not made.
    pub keep_normals: bool,
    /// Time each packet and keep the times in the frame (`Frame::time`); without it no
    /// packet is timed.
    pub keep_time: bool,
}

impl RenderOptions {
    /// A `width × height` frame through `traversal` with `settings`, as the sweeps and tests
    /// start from: gradient normals, Phong shading without shadows on black, all cores, no
    /// depth, normal or time map kept.
    pub fn new(
        width: u32,
        height: u32,
        traversal: &'static TraversalInfo,
        settings: SampleSettings,
    ) -> RenderOptions {
        RenderOptions {
            width,
            height,
            traversal,
            settings,
            normals: NormalMethod::Gradient,
            threads: 0,
            shade: ShadeMode::Phong,
            shadows: false,
            background: Vec3::ZERO,
            keep_depth: false,
            keep_normals: false,
            keep_time: false,
        }
    }
}

/// What a frame produced; `depth` is `+inf` and the normal zero where a ray misses. A map the
/// options did not keep is empty.
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub depth: Vec<f32>,
    pub normals: Vec<[f32; 3]>,
    /// Per pixel, the nanoseconds its 4×2 packet took to trace, find its normals and shade
    /// (the same over the packet's pixels; 0 where no ray was made). The clock is read before
    /// and after each packet, so a time holds part of one clock reading too.
    pub time: Vec<f32>,
    pub rgb: Vec<[u8; 3]>,
    pub hits: u64,
    /// Tracing and shading only.
    pub render_ms: f64,
    /// Work counted with the `stats` feature (zero without it).
    pub counters: Counters,
}

pub struct Renderer<'a> {
    pub iso: &'a Isosurface,
    pub camera: &'a Camera,
    pub phong: Phong<'a>,
    pub opts: &'a RenderOptions,
    /// The eye is in an unstored cell wholly inside the solid: every primary ray hits at 0.
    eye_in_interior: bool,
    /// The pixels whose rays can meet a stored cell (all of them with the eye inside the
    /// solid); the others keep the background without a ray being made.
    seen: PixelRect,
}

impl<'a> Renderer<'a> {
    pub fn new(
        iso: &'a Isosurface,
        camera: &'a Camera,
        lights: &'a [Light],
        material: &'a Material,
        opts: &'a RenderOptions,
    ) -> Self {
        let g = &iso.cells.grid;
        let centre = (g.world_min() + g.world_max()) * 0.5;
        let eye = g.frame.point_to_grid(camera.eye).as_vec3();
        let eye_in_interior = iso.cells.in_interior(eye);
        let seen = if eye_in_interior {
            PixelRect::whole(camera.width, camera.height)
        } else {
            // Every hit is in a stored cell, so inside the world box around them all.
            let [lo, hi] = iso.accel.bounds().map(|c| c.as_dvec3());
            let [lo, hi] = g.world_box(lo.min(hi), lo.max(hi));
            camera.box_pixels(lo, hi)
        };
        Renderer {
            iso,
            camera,
            phong: Phong::new(lights, material, centre),
            opts,
            eye_in_interior,
            seen,
        }
    }

    /// The first hit of a grid-space ray from `t = 0`, clipped to the grid box, with the box
    /// face it entered through.
    pub fn first_hit(&self, ray: &GridRay, scratch: &mut Scratch) -> Option<(Hit, Option<Vec3>)> {
        let max = self.iso.cells.grid.grid_max().as_vec3();
        let (enter, exit, axis) = clip_box(ray.origin, ray.dir, Vec3::ZERO, max)?;
        let t0 = enter.max(0.0);
        if t0 > exit {
            return None;
        }
        let cells = &self.iso.cells;
        let q = self.iso.query(&self.opts.settings);
        let hit = self.iso.accel.trace(q, ray, t0, exit, scratch)?;
        // The entry face counts only where the ray came in from outside the box.
        let face = match axis {
            Some(a) if enter >= 0.0 && hit.t <= t0 => {
                Some(cells.grid.frame.entry_face_normal(ray.dir, a))
            }
            _ => None,
        };
        Some((hit, face))
    }

    /// Traces the primary rays of one 4×2 block (lanes with `cols[l] == u32::MAX` are outside
    /// the image) as one packet, whose walk may start at the structure's node `entry`.
    fn trace_block(
        &self,
        primary: &PrimaryRays,
        cols: &[u32; LANES],
        rows: &[u32; LANES],
        entry: u32,
        scratch: &mut Scratch,
    ) -> BlockHits {
        let max = self.iso.cells.grid.grid_max().as_vec3();
        let (world, origin, dir) = primary.block(cols, rows);
        let mut out = BlockHits {
            hit: 0,
            t: [0.0; LANES],
            normal: [[0.0; LANES]; 3],
            dir: world,
        };
        let in_image = cols
            .iter()
            .enumerate()
            .fold(0u32, |m, (l, &c)| m | ((c != u32::MAX) as u32) << l);
        if self.eye_in_interior {
            // No stored cell holds the eye, so no cell would report it; the surface is all
            // around, at distance 0 (an eye inside the solid sees a hit at depth 0).
            out.hit = in_image;
            out.normal = world.map(|d| arr(-d));
            return out;
        }
        let mut p = RayPacket::from_lanes(origin, dir, [0.0; LANES], [0.0; LANES], 0);
        let (enter, exit) = clip_box8(&p, Vec3::ZERO, max);
        let t0 = enter.max(splat(0.0));
        let valid = non_empty(t0, exit) & in_image;
        if valid == 0 {
            return out;
        }
        // Lanes that miss the box of all stored cells meet no cell: the walk's first step,
        // taken here before the packet is handed over.
        let [lo, hi] = self.iso.accel.bounds();
        let (ce, cx) = clip_box8(&p, lo, hi);
        if non_empty(t0.fast_max(ce), exit.fast_min(cx)) & valid == 0 {
            return out;
        }
        (p.t0, p.t1, p.valid, p.entry) = (arr(t0), arr(exit), valid, entry);
        let q = self.iso.query(&self.opts.settings);
        let found = (self.opts.traversal.trace)(&*self.iso.accel, q, &p, scratch);
        let frame = &self.iso.cells.grid.frame;
        // A hit at the box entry of a ray from outside the box is on a cut face.
        let mut faces = [None; LANES];
        let (mut t, mut cell, mut lanes) = ([0.0; LANES], [0; LANES], 0u32);
        for l in 0..LANES {
            let Some(hit) = found.lane(l) else { continue };
            if hit.entered_inside && hit.t <= p.t0[l] {
                let ray = p.lane(l);
                if let Some((enter, _, Some(a))) = clip_box(ray.origin, ray.dir, Vec3::ZERO, max)
                    && enter >= 0.0
                {
                    faces[l] = Some(frame.entry_face_normal(ray.dir, a));
                }
            }
            if faces[l].is_none() {
                (t[l], cell[l], lanes) = (hit.t, hit.cell, lanes | 1 << l);
            }
        }
        // Gradient and smooth normals on lanes; box faces and what the lanes leave go one by
        // one.
        let (lane_normals, done) = match self.opts.normals {
            NormalMethod::Gradient => gradient_normals8(
                &self.iso.cells,
                &p,
                &t,
                &cell,
                lanes,
                &mut scratch.corners,
                (found.grad, found.graded),
            ),
            NormalMethod::Smooth => smooth_normals8(&self.iso.cells, &p, &t, &cell, lanes),
            _ => ([splat(0.0); 3], 0),
        };
        out.normal = lane_normals.map(arr);
        for (l, &face) in faces.iter().enumerate() {
            let Some(hit) = found.lane(l) else { continue };
            out.hit |= 1 << l;
            out.t[l] = hit.t;
            if done & (1 << l) == 0 {
                let ray = p.lane(l);
                let n = normal(&self.iso.cells, &hit, &ray, face, self.opts.normals);
                for a in 0..3 {
                    out.normal[a][l] = n[a];
                }
            }
        }
        out
    }

    /// Per light, the lanes of `lanes` (hits of block `b`) that the light reaches: one shadow
    /// packet per light, from each hit point (moved off the surface along its normal, so that
    /// the ray does not find its own start) towards the light, each lane lit unless it meets
    /// the surface before the light. The packets go through the frame's traversal mode, which
    /// gives every lane the hit its single ray would have, over the range up to the light,
    /// where any hit will do (`SampleSettings::any_hit`).
    fn shadow_lit(&self, b: &BlockHits, lanes: u32, scratch: &mut Scratch) -> Vec<u32> {
        let g = &self.iso.cells.grid;
        let offset = 1e-2 * g.frame.min_voxel();
        let max = g.grid_max().as_vec3();
        let settings = SampleSettings {
            any_hit: true,
            ..self.opts.settings
        };
        let q = self.iso.query(&settings);
        let point = |l: usize| {
            let dir = DVec3::from_array(b.dir.map(|d| d.as_array()[l] as f64));
            self.camera.eye + dir * b.t[l] as f64
        };
        self.phong
            .lights
            .iter()
            .map(|light| {
                let idle = GridRay {
                    origin: Vec3::ZERO,
                    dir: Vec3::X,
                };
                let (mut rays, mut t0, mut t1) = ([idle; LANES], [0.0; LANES], [0.0; LANES]);
                let (mut dist, mut valid, mut lit) = ([0.0f64; LANES], 0u32, 0u32);
                for l in (0..LANES).filter(|&l| lanes & (1 << l) != 0) {
                    let p = point(l);
                    let n = Vec3::from_array(b.normal.map(|n| n[l]));
                    let to = light.position - p;
                    dist[l] = to.length();
                    let ray = Ray {
                        origin: p + n.as_dvec3() * offset,
                        dir: to / dist[l],
                    }
                    .to_grid(&g.frame);
                    // In grid space `t` is still the world distance: the range ends at the
                    // light.
                    match clip_box(ray.origin, ray.dir, Vec3::ZERO, max) {
                        Some((enter, exit, _)) if enter.max(0.0) <= exit.min(dist[l] as f32) => {
                            (rays[l], t0[l], t1[l]) =
                                (ray, enter.max(0.0), exit.min(dist[l] as f32));
                            valid |= 1 << l;
                        }
                        // Nothing of the grid box lies between the point and the light.
                        _ => lit |= 1 << l,
                    }
                }
                if valid != 0 {
                    let packet = RayPacket::with_ranges(&rays, t0, t1, valid);
                    let found = (self.opts.traversal.trace)(&*self.iso.accel, q, &packet, scratch);
                    lit |= valid & !found.hit;
                }
                lit
            })
            .collect()
    }

    pub fn render(&self) -> Result<Frame> {
        let (w, h) = (self.opts.width, self.opts.height);
        if w == 0 || h == 0 {
            return Err(Error::Usage(
                "the image needs a width and height of at least 1".into(),
            ));
        }
        let pool = thread_pool(self.opts.threads)?;
        let start = Instant::now();
        let primary = PrimaryRays::new(self.camera, &self.iso.cells.grid.frame);
        let n = (w * h) as usize;
        let bg = to_srgb8(self.opts.background);
        let mut frame = Frame {
            width: w,
            height: h,
            depth: Vec::new(),
            normals: Vec::new(),
            time: Vec::new(),
            rgb: Vec::new(),
            hits: 0,
            render_ms: 0.0,
            counters: Counters::default(),
        };
        // One band of BAND image rows per task, its tiles left to right: each task writes
        // straight into its own rows of the frame.
        let band = (BAND * w) as usize;
        let keep_depth = self.opts.keep_depth || self.opts.shade == ShadeMode::Depth;
        let (counters, hits) = pool.install(|| {
            // The buffers are made on the pool's threads, each filling a share: a frame's
            // 5 MB written by one thread alone took 0.6 ms, 3% of a two-thread frame. The maps
            // (4 of those 5 MB) only where they are kept.
            let len = |keep: bool| if keep { n } else { 0 };
            frame.depth = (0..len(keep_depth))
                .into_par_iter()
                .map(|_| f32::INFINITY)
                .collect();
            frame.normals = (0..len(self.opts.keep_normals))
                .into_par_iter()
                .map(|_| [0.0; 3])
                .collect();
            frame.time = (0..len(self.opts.keep_time))
                .into_par_iter()
                .map(|_| 0.0)
                .collect();
            frame.rgb = (0..n).into_par_iter().map(|_| bg).collect();
            let bands = n.div_ceil(band);
            let normals = band_rows(&mut frame.normals, band, bands);
            let time = band_rows(&mut frame.time, band, bands);
            band_rows(&mut frame.depth, band, bands)
                .into_par_iter()
                .zip(normals)
                .zip(time)
                .zip(frame.rgb.par_chunks_mut(band))
                .enumerate()
                .map_init(
                    Scratch::default,
                    |scratch, (i, (((depth, normals), time), rgb))| {
                        let mut out = Band {
                            y0: i as u32 * BAND,
                            depth,
                            normals,
                            time,
                            rgb,
                            hits: 0,
                        };
                        for x0 in (0..w).step_by(TILE as usize) {
                            if self.seen.meets(x0, x0 + TILE, out.y0, out.y0 + BAND) {
                                if self.opts.keep_time {
                                    self.tile::<true>(&primary, x0, &mut out, scratch);
                                } else {
                                    self.tile::<false>(&primary, x0, &mut out, scratch);
                                }
                            }
                        }
                        (std::mem::take(&mut scratch.counters), out.hits)
                    },
                )
                .reduce(
                    || (Counters::default(), 0),
                    |(mut a, ha), (b, hb)| {
                        a.add(&b);
                        (a, ha + hb)
                    },
                )
        });
        frame.counters = counters;
        frame.hits = hits;
        if self.opts.shade == ShadeMode::Depth {
            depth_shade(&frame.depth, &mut frame.rgb, self.opts.background);
        }
        frame.render_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(frame)
    }

    /// Traces and shades the tile at column `x0` of a band, in 4×2 blocks. (Kept out of line:
    /// it is the unit a profile of the render loop looks for.)
    #[inline(never)]
    /// With `TIMED`, each packet's time goes to `out.time`; the untimed loop reads no clock and
    /// tests nothing for it.
    fn tile<const TIMED: bool>(
        &self,
        primary: &PrimaryRays,
        x0: u32,
        out: &mut Band,
        scratch: &mut Scratch,
    ) {
        let (w, h) = (self.opts.width, self.opts.height);
        let (x1, y1) = ((x0 + TILE).min(w), (out.y0 + BAND).min(h));
        // Where the tile's packet walks may start: found once for all of its rays.
        let entry = self
            .iso
            .accel
            .entry(&primary.frustum([x0, x1 - 1], [out.y0, y1 - 1]));
        for by in (out.y0..y1).step_by(BLOCK_H as usize) {
            for bx in (x0..x1).step_by(BLOCK_W as usize) {
                if !self.seen.meets(bx, bx + BLOCK_W, by, by + BLOCK_H) {
                    continue;
                }
                let start = TIMED.then(Instant::now);
                'block: {
                    let px = |l: usize| (bx + l as u32 % BLOCK_W, by + l as u32 / BLOCK_W);
                    let inside = |l: usize| px(l).0 < x1 && px(l).1 < y1;
                    let cols = std::array::from_fn(|l| if inside(l) { px(l).0 } else { u32::MAX });
                    let rows = std::array::from_fn(|l| if inside(l) { px(l).1 } else { u32::MAX });
                    let b = self.trace_block(primary, &cols, &rows, entry, scratch);
                    if b.hit == 0 {
                        break 'block;
                    }
                    let index = |l: usize| {
                        let (x, y) = px(l);
                        ((y - out.y0) * w + x) as usize
                    };
                    let hit_lanes = || (0..LANES).filter(|&l| b.hit & (1 << l) != 0);
                    if !out.depth.is_empty() {
                        for l in hit_lanes() {
                            out.depth[index(l)] = b.t[l];
                        }
                    }
                    if !out.normals.is_empty() {
                        for l in hit_lanes() {
                            out.normals[index(l)] = b.normal.map(|n| n[l]);
                        }
                    }
                    out.hits += b.hit.count_ones() as u64;
                    if self.opts.shade != ShadeMode::Phong {
                        break 'block;
                    }
                    if self.opts.shadows {
                        // Shadow rays go in packets, one a light; shading goes pixel by pixel.
                        let lit = self.shadow_lit(&b, b.hit, scratch);
                        for l in hit_lanes() {
                            let dir = Vec3::from_array(b.dir.map(|d| d.as_array()[l]));
                            let ray = Ray {
                                origin: self.camera.eye,
                                dir: dir.as_dvec3(),
                            };
                            let n = Vec3::from_array(b.normal.map(|n| n[l]));
                            let p = ray.origin + ray.dir * b.t[l] as f64;
                            let c = self
                                .phong
                                .shade(p, n, dir, |i, _, _| lit[i] & (1 << l) != 0);
                            out.rgb[index(l)] = to_srgb8(c);
                        }
                    } else {
                        // Without shadows, the block's hits are shaded together on lanes.
                        let c = self.phong.shade8(
                            self.camera.eye,
                            &b.dir,
                            F8::from(b.t),
                            &b.normal.map(F8::from),
                        );
                        let c = to_srgb8_x8(&c);
                        for l in hit_lanes() {
                            out.rgb[index(l)] = c[l];
                        }
                    }
                }
                // The packet's time over its pixels.
                let Some(start) = start else { continue };
                let ns = start.elapsed().as_nanos() as f32;
                for y in by..(by + BLOCK_H).min(y1) {
                    let row = ((y - out.y0) * w) as usize;
                    out.time[row + bx as usize..row + (bx + BLOCK_W).min(x1) as usize].fill(ns);
                }
            }
        }
    }
}

/// What the primary rays of a 4×2 block found, on lanes as the shading takes them.
struct BlockHits {
    /// Lanes that hit: only theirs of `t` and `normal` are set.
    hit: u32,
    t: [f32; LANES],
    normal: [[f32; LANES]; 3],
    /// Unit world directions.
    dir: [F8; 3],
}

/// A band's rows of the frame, as one task fills them.
struct Band<'a> {
    /// The band's first image row.
    y0: u32,
    /// The band's rows of the maps; empty where a map is not kept.
    depth: &'a mut [f32],
    normals: &'a mut [[f32; 3]],
    time: &'a mut [f32],
    rgb: &'a mut [[u8; 3]],
    hits: u64,
}

/// A map's rows for each of `bands` bands: its chunks of `band` pixels, or an empty slice per
/// band where the map is not kept.
fn band_rows<T>(map: &mut [T], band: usize, bands: usize) -> Vec<&mut [T]> {
    if map.is_empty() {
        (0..bands).map(|_| &mut [][..]).collect()
    } else {
        map.chunks_mut(band).collect()
    }
}

/// Grey by depth between the nearest and farthest hit: near white, far dark grey.
fn depth_shade(depth: &[f32], rgb: &mut [[u8; 3]], background: Vec3) {
    let (lo, hi) = depth
        .iter()
        .filter(|d| d.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &d| {
            (a.min(d), b.max(d))
        });
    let range = (hi - lo).max(1e-6);
    let bg = to_srgb8(background);
    for (c, &d) in rgb.iter_mut().zip(depth) {
        *c = if d.is_finite() {
            to_srgb8(Vec3::splat(1.0 - 0.85 * (d - lo) / range))
        } else {
            bg
        };
    }
}

/// The pool of `threads` workers, started once per thread count and kept for the process:
/// starting threads for every frame put their start-up into short frames' times.
pub fn thread_pool(threads: usize) -> Result<Arc<rayon::ThreadPool>> {
    static POOLS: Mutex<Vec<(usize, Arc<rayon::ThreadPool>)>> = Mutex::new(Vec::new());
    let mut pools = POOLS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, p)) = pools.iter().find(|(n, _)| *n == threads) {
        return Ok(p.clone());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map(Arc::new)
        .map_err(|e| Error::Usage(format!("cannot start {threads} threads: {e}")))?;
    pools.push((threads, pool.clone()));
    Ok(pool)
}
