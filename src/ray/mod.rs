//! Rays, the camera that makes them (SPEC 3), and what rays find.
//!
//! Rays are made in world space in f64 and carried into grid space (node index space) for
//! traversal by the grid's [`Frame`], once per ray: a [`GridRay`] one at a
//! time, a [`RayPacket`] eight at a time on lanes. The ray parameter `t` is unchanged by that
//! map, so it stays the world distance from the eye. What a ray finds is a [`Hit`]; what a
//! packet finds, lane by lane, is [`PacketHits`]. A tile of primary rays is bounded by its
//! [`Frustum`], for a structure's entry point.

pub mod camera;
pub mod frustum;
pub mod hit;
pub mod packet;

use glam::{DVec3, Vec3};

pub use camera::Camera;
pub use frustum::Frustum;
pub use hit::{Hit, PacketHits};
pub use packet::RayPacket;

use crate::field::Frame;

/// A world-space ray with a unit direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: DVec3,
    pub dir: DVec3,
}

impl Ray {
    pub fn to_grid(&self, frame: &Frame) -> GridRay {
        GridRay::new(
            frame.point_to_grid(self.origin).as_vec3(),
            frame.dir_to_grid(self.dir).as_vec3(),
        )
    }
}

/// A ray in grid space: `origin + t * dir`, with `t` in world units. Rays made by
/// [`GridRay::new`] (and every packet) have no subnormal direction component: the walks of
/// every structure take such a component as the zero it is nearly, the same way.
#[derive(Clone, Copy, Debug)]
pub struct GridRay {
    pub origin: Vec3,
    pub dir: Vec3,
}

impl GridRay {
    /// The ray with subnormal direction components made zero of their sign
    /// ([`crate::simd::flush_subnormal`]).
    pub fn new(origin: Vec3, dir: Vec3) -> GridRay {
        let tiny = dir.abs().cmplt(Vec3::splat(f32::MIN_POSITIVE));
        GridRay {
            origin,
            dir: Vec3::select(tiny, Vec3::ZERO.copysign(dir), dir),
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

/// `[t_min, t_max]` clipped to the box `[lo, hi]` (empty where `t_min > t_max`), with `inv`
/// zero on the ray's zero direction components, which keep the whole line where the origin is
/// inside that slab and nothing otherwise.
#[inline]
pub fn clip_range(
    ray: &GridRay,
    inv: Vec3,
    lo: Vec3,
    hi: Vec3,
    t_min: f32,
    t_max: f32,
) -> (f32, f32) {
    let (mut a, mut b) = (t_min, t_max);
    for k in 0..3 {
        let (o, d) = (ray.origin[k], ray.dir[k]);
        if d == 0.0 {
            if o < lo[k] || o > hi[k] {
                return (f32::INFINITY, f32::NEG_INFINITY);
            }
            continue;
        }
        let (n, f) = ((lo[k] - o) * inv[k], (hi[k] - o) * inv[k]);
        a = a.max(n.min(f));
        b = b.min(n.max(f));
    }
    (a, b)
}
