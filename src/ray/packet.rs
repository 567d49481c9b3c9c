//! Rays in packets of eight, structure of arrays: [`RayPacket`] with its lanes' ranges and
//! mask, the primary rays of a 4×2 pixel block made on lanes, and the 8-lane box clip.
//! Directions are made in f32 on lanes from per-column and per-row camera terms computed once
//! a frame in f64; they agree with [`super::Camera::ray`] to f32 rounding.

use glam::Vec3;

use super::frustum::plane_normal;
use super::{Camera, Frustum, GridRay};
use crate::field::Frame;
use crate::field::frame::DirToGrid;
use crate::simd::{F8, LANES, bits, eq, finite, flush_subnormal, ge, inverse, le, select, splat};

/// Eight grid-space rays on lanes, with their inverse directions, the `t` range of each that
/// is to be searched (clipped to the grid box), and which lanes hold a ray at all (`valid`).
#[derive(Clone, Copy, Debug)]
pub struct RayPacket {
    pub origin: [F8; 3],
    pub dir: [F8; 3],
    /// `simd::inverse` of `dir`: zero components give a signed infinity.
    pub inv: [F8; 3],
    pub t0: [f32; LANES],
    pub t1: [f32; LANES],
    pub valid: u32,
    /// The node of the structure where the packet's walk may start instead of its root, found
    /// for the frustum of the packet's rays by `Accel::entry` (0: the root).
    pub entry: u32,
}

impl RayPacket {
    /// The rays as lanes, every lane valid over the whole line (for kernels that take their
    /// segments apart).
    pub fn new(rays: &[GridRay; LANES]) -> RayPacket {
        RayPacket::with_ranges(
            rays,
            [f32::NEG_INFINITY; LANES],
            [f32::INFINITY; LANES],
            (1 << LANES) - 1,
        )
    }

    /// The rays with their ranges and mask.
    pub fn with_ranges(
        rays: &[GridRay; LANES],
        t0: [f32; LANES],
        t1: [f32; LANES],
        valid: u32,
    ) -> RayPacket {
        let get = |f: &dyn Fn(&GridRay) -> f32| {
            F8::from(std::array::from_fn::<f32, LANES, _>(|i| f(&rays[i])))
        };
        let origin = [
            get(&|r| r.origin.x),
            get(&|r| r.origin.y),
            get(&|r| r.origin.z),
        ];
        let dir = [get(&|r| r.dir.x), get(&|r| r.dir.y), get(&|r| r.dir.z)];
        RayPacket::from_lanes(origin, dir, t0, t1, valid)
    }

    /// A packet from lanes; subnormal direction components become zero
    /// ([`crate::simd::flush_subnormal`]).
    #[inline]
    pub fn from_lanes(
        origin: [F8; 3],
        dir: [F8; 3],
        t0: [f32; LANES],
        t1: [f32; LANES],
        valid: u32,
    ) -> RayPacket {
        let dir = dir.map(flush_subnormal);
        RayPacket {
            origin,
            dir,
            inv: dir.map(inverse),
            t0,
            t1,
            valid,
            entry: 0,
        }
    }

    /// Lane `l` as a single ray.
    #[inline]
    pub fn lane(&self, l: usize) -> GridRay {
        let o = self.origin.map(|x| x.as_array()[l]);
        let d = self.dir.map(|x| x.as_array()[l]);
        GridRay {
            origin: Vec3::from_array(o),
            dir: Vec3::from_array(d),
        }
    }
}

/// Per-lane entry and exit of the box `[lo, hi]` for the packet's rays (all lanes), the
/// lane twin of [`super::clip_box`]: a zero direction component keeps the whole line where the
/// origin is inside that slab, else nothing. Empty where `enter > exit`.
#[inline]
pub fn clip_box8(rays: &RayPacket, lo: Vec3, hi: Vec3) -> (F8, F8) {
    clip_box8_with(rays, [false; 3], lo, hi)
}

/// The axes on which every lane's inverse direction is finite (and so nonzero): there a slab
/// clip cannot meet a NaN or a zero direction, and `clip_box8_with` takes the short way.
#[inline]
pub fn finite_axes(rays: &RayPacket) -> [bool; 3] {
    rays.inv.map(|i| bits(finite(i)) == (1 << LANES) - 1)
}

/// [`clip_box8`] with the axes of `finite` (see [`finite_axes`]) clipped without the zero and
/// NaN cases, which cannot arise there: the same result, bit for bit, in fewer steps.
#[inline]
pub fn clip_box8_with(rays: &RayPacket, finite: [bool; 3], lo: Vec3, hi: Vec3) -> (F8, F8) {
    let inv = &rays.inv;
    let inf = splat(f32::INFINITY);
    let mut enter = -inf;
    let mut exit = inf;
    for a in 0..3 {
        let (o, d) = (rays.origin[a], rays.dir[a]);
        let (l, h) = (splat(lo[a]), splat(hi[a]));
        let ta = (l - o) * inv[a];
        let tb = (h - o) * inv[a];
        if finite[a] {
            // Finite `ta` and `tb`: the NaN-aware min and max are the plain ones.
            enter = enter.fast_max(ta.fast_min(tb));
            exit = exit.fast_min(ta.fast_max(tb));
            continue;
        }
        let zero = eq(d, splat(0.0));
        let inside = ge(o, l) & le(o, h);
        let near = select(zero, select(inside, -inf, inf), ta.min(tb));
        let far = select(zero, select(inside, inf, -inf), ta.max(tb));
        enter = enter.max(near);
        exit = exit.min(far);
    }
    (enter, exit)
}

/// A frame's primary rays, made a 4×2 block at a time.
pub struct PrimaryRays {
    eye_grid: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    /// Takes unit world directions to grid directions.
    to_grid: DirToGrid,
    /// Per column: the image-plane x of SPEC 3; per row: y.
    xs: Vec<f32>,
    ys: Vec<f32>,
    /// Per column, the unit normal of the plane of its rays through the eye, facing the
    /// columns after it; per row, the same facing the rows below it (`frustum`).
    col_planes: Vec<Vec3>,
    row_planes: Vec<Vec3>,
}

impl PrimaryRays {
    pub fn new(camera: &Camera, frame: &Frame) -> PrimaryRays {
        let (w, h) = (camera.width as f64, camera.height as f64);
        let aspect = w / h;
        let mut rays = PrimaryRays {
            eye_grid: frame.point_to_grid(camera.eye).as_vec3(),
            forward: camera.forward.as_vec3(),
            right: camera.right.as_vec3(),
            up: camera.up.as_vec3(),
            to_grid: frame.dir_to_grid_lanes(),
            xs: (0..camera.width)
                .map(|c| ((2.0 * (c as f64 + 0.5) / w - 1.0) * camera.tan_half * aspect) as f32)
                .collect(),
            ys: (0..camera.height)
                .map(|r| ((1.0 - 2.0 * (r as f64 + 0.5) / h) * camera.tan_half) as f32)
                .collect(),
            col_planes: Vec::new(),
            row_planes: Vec::new(),
        };
        // Each line's plane from its two ends, the image's far corners apart; it faces the
        // next line (or away from the one before, for the last).
        let (w, h) = (camera.width, camera.height);
        let (last_c, last_r) = (w.saturating_sub(1), h.saturating_sub(1));
        let planes = |n: u32, ends: &dyn Fn(u32) -> [(u32, u32); 3]| -> Vec<Vec3> {
            let pixels: Vec<(u32, u32)> = (0..n).flat_map(ends).collect();
            let d = rays.dirs(&pixels);
            let lines: Vec<&[Vec3]> = d.chunks(3).collect();
            let mid = |i: usize| lines[i][2];
            (0..lines.len())
                .map(|i| {
                    // Towards the next line's middle ray, or from the one before (a single
                    // line's slab needs no side).
                    let towards = match (lines.get(i + 1), i.checked_sub(1)) {
                        (Some(_), _) => mid(i + 1) - mid(i),
                        (None, Some(before)) => mid(i) - mid(before),
                        (None, None) => Vec3::ZERO,
                    };
                    plane_normal(lines[i][0], lines[i][1], towards)
                })
                .collect()
        };
        let cols = planes(w, &|c| [(c, 0), (c, last_r), (c, h / 2)]);
        let rows = planes(h, &|r| [(0, r), (last_c, r), (w / 2, r)]);
        (rays.col_planes, rays.row_planes) = (cols, rows);
        rays
    }

    /// The grid directions of the rays of `pixels` (column, row), as [`PrimaryRays::block`]
    /// makes them, eight at a time.
    fn dirs(&self, pixels: &[(u32, u32)]) -> Vec<Vec3> {
        let mut out = Vec::with_capacity(pixels.len());
        for chunk in pixels.chunks(LANES) {
            let at = |l: usize| chunk[l.min(chunk.len() - 1)];
            let cols = std::array::from_fn(|l| at(l).0);
            let rows = std::array::from_fn(|l| at(l).1);
            let (_, _, d) = self.block(&cols, &rows);
            let d = d.map(crate::simd::arr);
            out.extend((0..chunk.len()).map(|l| Vec3::new(d[0][l], d[1][l], d[2][l])));
        }
        out
    }

    /// The rays of pixels `cols[l]`, `rows[l]` (lanes with `cols[l] == u32::MAX` are unused and
    /// get the forward ray): unit world directions, and the grid-space rays' origins and
    /// directions.
    pub fn block(&self, cols: &[u32; LANES], rows: &[u32; LANES]) -> ([F8; 3], [F8; 3], [F8; 3]) {
        let x = F8::from(std::array::from_fn::<f32, LANES, _>(|l| {
            self.xs.get(cols[l] as usize).copied().unwrap_or(0.0)
        }));
        let y = F8::from(std::array::from_fn::<f32, LANES, _>(|l| {
            self.ys.get(rows[l] as usize).copied().unwrap_or(0.0)
        }));
        let mut d = [splat(0.0); 3];
        for (a, d) in d.iter_mut().enumerate() {
            *d = splat(self.forward[a]) + x * splat(self.right[a]) + y * splat(self.up[a]);
        }
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let world = d.map(|c| c / len);
        let origin = self.eye_grid.to_array().map(splat);
        let dir = self.to_grid.apply(world);
        (world, origin, dir)
    }

    /// The frustum of the pixels in columns `cols[0]..=cols[1]` and rows `rows[0]..=rows[1]`:
    /// between the planes of its first and last columns and rows.
    pub fn frustum(&self, cols: [u32; 2], rows: [u32; 2]) -> Frustum {
        let (c, r) = (&self.col_planes, &self.row_planes);
        let normals = [
            c[cols[0] as usize],
            -c[cols[1] as usize],
            r[rows[0] as usize],
            -r[rows[1] as usize],
        ];
        Frustum::new(self.eye_grid, normals)
    }
}

/// Which lanes of a clip are non-empty.
#[inline]
pub fn non_empty(enter: F8, exit: F8) -> u32 {
    bits(le(enter, exit))
}
