//! Rays and the camera that makes them (SPEC 3).
//!
//! Rays are made in world space in f64 and carried into grid space (node index space) for
//! traversal: `origin_grid = (eye - grid.origin) / spacing`, `dir_grid = dir / spacing`. The ray
//! parameter `t` is unchanged by that map, so it stays the world distance from the eye.

pub mod camera;
pub mod packet;

use glam::{DVec3, Vec3};

pub use camera::Camera;

use crate::field::Grid;
use crate::sample::GridRay;

/// A world-space ray with a unit direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: DVec3,
    pub dir: DVec3,
}

impl Ray {
    pub fn to_grid(&self, grid: &Grid) -> GridRay {
        GridRay {
            origin: ((self.origin - grid.origin) / grid.spacing).as_vec3(),
            dir: (self.dir / grid.spacing).as_vec3(),
        }
    }
}

/// Where a ray meets an axis-aligned box, without dividing by zero direction components.
/// Returns `(t_enter, t_exit, entry_axis)` with `t_enter <= t_exit`; `entry_axis` is the axis
/// whose slab gave `t_enter` (`None` when no slab bounds it from below, e.g. the origin is
/// inside). A component of exactly zero either keeps the whole line (origin inside the slab)
/// or misses.
#[inline]
pub fn clip_box(origin: Vec3, dir: Vec3, lo: Vec3, hi: Vec3) -> Option<(f32, f32, Option<usize>)> {
    let mut t0 = f32::NEG_INFINITY;
    let mut t1 = f32::INFINITY;
    let mut axis = None;
    for a in 0..3 {
        let (o, d) = (origin[a], dir[a]);
        if d == 0.0 {
            if o < lo[a] || o > hi[a] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d;
        let (mut near, mut far) = ((lo[a] - o) * inv, (hi[a] - o) * inv);
        if near > far {
            std::mem::swap(&mut near, &mut far);
        }
        if near > t0 {
            t0 = near;
            axis = Some(a);
        }
        t1 = t1.min(far);
    }
    (t0 <= t1).then_some((t0, t1, axis))
}

/// The outward normal of the box face a ray enters through along `axis`.
pub fn entry_face_normal(dir: Vec3, axis: usize) -> Vec3 {
    let mut n = Vec3::ZERO;
    n[axis] = if dir[axis] > 0.0 { -1.0 } else { 1.0 };
    n
}
