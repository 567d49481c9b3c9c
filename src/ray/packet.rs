//! Rays in packets of eight, structure of arrays: the primary rays of a 4×2 pixel block made
//! on lanes, and the 8-lane box clip. Directions are made in f32 on lanes from per-column and
//! per-row camera terms computed once a frame in f64; they agree with [`super::Camera::ray`]
//! to f32 rounding.

use glam::Vec3;

use super::Camera;
use crate::field::Grid;
use crate::sample::GridRay;
use crate::simd::{F8, LANES, arr, bits, eq, finite, ge, le, select, splat};

/// Eight grid-space rays in structure-of-arrays form.
#[derive(Clone, Copy, Debug)]
pub struct Rays8 {
    pub origin: [F8; 3],
    pub dir: [F8; 3],
}

impl Rays8 {
    pub fn new(rays: &[GridRay; LANES]) -> Rays8 {
        let get = |f: &dyn Fn(&GridRay) -> f32| {
            F8::from(std::array::from_fn::<f32, LANES, _>(|i| f(&rays[i])))
        };
        Rays8 {
            origin: [
                get(&|r| r.origin.x),
                get(&|r| r.origin.y),
                get(&|r| r.origin.z),
            ],
            dir: [get(&|r| r.dir.x), get(&|r| r.dir.y), get(&|r| r.dir.z)],
        }
    }

    /// The lanes as single rays.
    pub fn lanes(&self) -> [GridRay; LANES] {
        let o = self.origin.map(arr);
        let d = self.dir.map(arr);
        std::array::from_fn(|l| GridRay {
            origin: Vec3::new(o[0][l], o[1][l], o[2][l]),
            dir: Vec3::new(d[0][l], d[1][l], d[2][l]),
        })
    }
}

/// Per-lane entry and exit of the box `[lo, hi]` for rays with inverse directions `inv`, the
/// lane twin of [`super::clip_box`]: a zero direction component keeps the whole line where the
/// origin is inside that slab, else nothing. Empty where `enter > exit`.
#[inline]
pub fn clip_box8(rays: &Rays8, inv: &[F8; 3], lo: Vec3, hi: Vec3) -> (F8, F8) {
    clip_box8_with(rays, inv, [false; 3], lo, hi)
}

/// The axes on which every lane's inverse direction is finite (and so nonzero): there a slab
/// clip cannot meet a NaN or a zero direction, and `clip_box8_with` takes the short way.
#[inline]
pub fn finite_axes(inv: &[F8; 3]) -> [bool; 3] {
    inv.map(|i| bits(finite(i)) == (1 << LANES) - 1)
}

/// [`clip_box8`] with the axes of `finite` (see [`finite_axes`]) clipped without the zero and
/// NaN cases, which cannot arise there: the same result, bit for bit, in fewer steps.
#[inline]
pub fn clip_box8_with(
    rays: &Rays8,
    inv: &[F8; 3],
    finite: [bool; 3],
    lo: Vec3,
    hi: Vec3,
) -> (F8, F8) {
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
    inv_spacing: Vec3,
    /// Per column: the image-plane x of SPEC 3; per row: y.
    xs: Vec<f32>,
    ys: Vec<f32>,
}

impl PrimaryRays {
    pub fn new(camera: &Camera, grid: &Grid) -> PrimaryRays {
        let (w, h) = (camera.width as f64, camera.height as f64);
        let aspect = w / h;
        PrimaryRays {
            eye_grid: ((camera.eye - grid.origin) / grid.spacing).as_vec3(),
            forward: camera.forward.as_vec3(),
            right: camera.right.as_vec3(),
            up: camera.up.as_vec3(),
            inv_spacing: grid.spacing.recip().as_vec3(),
            xs: (0..camera.width)
                .map(|c| ((2.0 * (c as f64 + 0.5) / w - 1.0) * camera.tan_half * aspect) as f32)
                .collect(),
            ys: (0..camera.height)
                .map(|r| ((1.0 - 2.0 * (r as f64 + 0.5) / h) * camera.tan_half) as f32)
                .collect(),
        }
    }

    /// The rays of pixels `cols[l]`, `rows[l]` (lanes with `cols[l] == u32::MAX` are unused and
    /// get the forward ray): unit world directions, and grid-space rays.
    pub fn block(&self, cols: &[u32; LANES], rows: &[u32; LANES]) -> ([F8; 3], Rays8) {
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
        let rays = Rays8 {
            origin: self.eye_grid.to_array().map(splat),
            dir: [0, 1, 2].map(|a| world[a] * splat(self.inv_spacing[a])),
        };
        (world, rays)
    }
}

/// Which lanes of a clip are non-empty.
#[inline]
pub fn non_empty(enter: F8, exit: F8) -> u32 {
    bits(le(enter, exit))
}
