//! The map between world space and grid space (the grid's node index space), the one place
//! that knows it: rays, the culling box, the float64 reference, normals and box faces all go
//! through [`Frame`], once per ray or per hit, never per sample.
//!
//! Today a frame is axis-aligned: node (i, j, k) sits at `origin + (i, j, k) * spacing`. Points
//! map by `(p − origin) / spacing`, directions by `d / spacing`, and gradients (covectors) the
//! other way, `∇_world = ∇_grid / spacing`. A ray's parameter `t` is unchanged by the map, so it
//! stays the world distance from the eye. An affine frame (rotated, sheared, flipped volume files)
//! changes the bodies of these methods and nothing that calls them.

use glam::{DVec3, Vec3};

use crate::simd::{F8, splat};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// World position of node (0, 0, 0).
    pub origin: DVec3,
    /// World distance between neighbouring nodes along each axis.
    pub spacing: DVec3,
}

impl Frame {
    pub fn new(origin: DVec3, spacing: DVec3) -> Frame {
        Frame { origin, spacing }
    }

    /// A world point in grid coordinates.
    #[inline]
    pub fn point_to_grid(&self, p: DVec3) -> DVec3 {
        (p - self.origin) / self.spacing
    }

    /// A world direction (or displacement) in grid coordinates.
    #[inline]
    pub fn dir_to_grid(&self, d: DVec3) -> DVec3 {
        d / self.spacing
    }

    /// A grid point in world coordinates.
    #[inline]
    pub fn point_to_world(&self, p: DVec3) -> DVec3 {
        self.origin + p * self.spacing
    }

    /// A grid direction in world coordinates, in f32 (for a ray's facing normal).
    #[inline]
    pub fn dir_to_world(&self, d: Vec3) -> Vec3 {
        d * self.spacing.as_vec3()
    }

    /// A gradient in grid units as a world gradient: `∂/∂x_world = ∂/∂x_grid / spacing`, in f32
    /// as the normals take it. Not normalised.
    #[inline]
    pub fn gradient_to_world(&self, g: Vec3) -> Vec3 {
        g / self.spacing.as_vec3()
    }

    /// [`Frame::gradient_to_world`] in f64 (the reference's normals).
    #[inline]
    pub fn gradient_to_world_f64(&self, g: DVec3) -> DVec3 {
        g / self.spacing
    }

    /// [`Frame::gradient_to_world`] on lanes, bit for bit.
    #[inline]
    pub fn gradient_to_world8(&self, g: [F8; 3]) -> [F8; 3] {
        let s = self.spacing.as_vec3();
        [0, 1, 2].map(|a| g[a] / splat(s[a]))
    }

    /// Per-axis factors that take unit world directions on lanes to grid directions:
    /// `d_grid = d_world * factor` (f32, as the primary rays are made).
    #[inline]
    pub fn dir_to_grid_factors(&self) -> Vec3 {
        self.spacing.recip().as_vec3()
    }

    /// The outward unit world normal of the grid box face along `axis` that a grid-space ray
    /// with direction `dir` enters through. An axis-aligned frame keeps the face's grid normal
    /// (`±` the axis), exactly.
    #[inline]
    pub fn entry_face_normal(&self, dir: Vec3, axis: usize) -> Vec3 {
        let mut n = Vec3::ZERO;
        n[axis] = if dir[axis] > 0.0 { -1.0 } else { 1.0 };
        n
    }

    /// The shortest node spacing: a length below every voxel's edges.
    pub fn min_voxel(&self) -> f64 {
        self.spacing.min_element()
    }

    /// The length of a world displacement measured in voxels: `|d / spacing|`.
    pub fn voxels(&self, d_world: DVec3) -> f64 {
        self.dir_to_grid(d_world).length()
    }
}
