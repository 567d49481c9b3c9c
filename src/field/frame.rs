//! The map between world space and grid space (the grid's node index space), the one place
//! that knows it: rays, the culling box, the float64 reference, normals and box faces all go
//! through [`Frame`], once per ray or per hit, never per sample.
//!
//! A frame is affine: node (i, j, k) sits at `origin + M (i, j, k)`. Most grids are axis-aligned,
//! `M = diag(spacing)`: points map by `(p − origin) / spacing`, directions by `d / spacing`, and
//! gradients (covectors) the other way, `∇_world = ∇_grid / spacing`. A rotated or sheared volume
//! file (an oblique MRI series) keeps its matrix: points map by `M⁻¹ (p − origin)`, directions by
//! `M⁻¹ d`, gradients by `M⁻ᵀ`, so sampling stays trilinear in the file's own grid. Either way a
//! ray's parameter `t` is unchanged by the map, so it stays the world distance from the eye.
//!
//! Invariant: an axis-aligned frame never takes the matrix path, so its arithmetic (and every
//! picture of an axis-aligned grid) is exactly that of a frame without one.

use glam::{DMat3, DVec3, Mat3, Vec3};

use crate::simd::{F8, splat};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// World position of node (0, 0, 0).
    pub origin: DVec3,
    /// World distance between neighbouring nodes along each axis (the lengths of `M`'s columns).
    pub spacing: DVec3,
    /// `M` and `M⁻¹` of a frame that is not axis-aligned; `None` for `diag(spacing)`.
    linear: Option<Linear>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Linear {
    m: DMat3,
    inv: DMat3,
    /// `M⁻ᵀ` in f32, for normals.
    inv_t: Mat3,
}

impl Frame {
    pub fn new(origin: DVec3, spacing: DVec3) -> Frame {
        Frame {
            origin,
            spacing,
            linear: None,
        }
    }

    /// The frame whose index axis `a` steps by `axes[a]` in the world; axis-aligned axes (each
    /// along its own world axis, positively) give the frame of [`Frame::new`]. `None` where the
    /// axes are not independent (a zero or flat voxel) or not finite.
    pub fn affine(origin: DVec3, axes: [DVec3; 3]) -> Option<Frame> {
        let m = DMat3::from_cols(axes[0], axes[1], axes[2]);
        let det = m.determinant();
        let lengths = DVec3::new(axes[0].length(), axes[1].length(), axes[2].length());
        if !(det.is_finite() && origin.is_finite())
            || det.abs() <= 1e-12 * lengths.element_product()
        {
            return None;
        }
        let aligned =
            (0..3).all(|a| (0..3).all(|b| (a == b) == (axes[a][b] != 0.0)) && axes[a][a] > 0.0);
        if aligned {
            let spacing = DVec3::new(axes[0].x, axes[1].y, axes[2].z);
            return Some(Frame::new(origin, spacing));
        }
        let inv = m.inverse();
        Some(Frame {
            origin,
            spacing: lengths,
            linear: Some(Linear {
                m,
                inv,
                inv_t: inv.transpose().as_mat3(),
            }),
        })
    }

    /// Whether the grid's axes are the world's, each scaled by its spacing.
    pub fn is_axis_aligned(&self) -> bool {
        self.linear.is_none()
    }

    /// The index-to-world matrix `M`.
    pub fn matrix(&self) -> DMat3 {
        match &self.linear {
            Some(l) => l.m,
            None => DMat3::from_diagonal(self.spacing),
        }
    }

    /// A world point in grid coordinates.
    #[inline]
    pub fn point_to_grid(&self, p: DVec3) -> DVec3 {
        match &self.linear {
            Some(l) => l.inv * (p - self.origin),
            None => (p - self.origin) / self.spacing,
        }
    }

    /// A world direction (or displacement) in grid coordinates.
    #[inline]
    pub fn dir_to_grid(&self, d: DVec3) -> DVec3 {
        match &self.linear {
            Some(l) => l.inv * d,
            None => d / self.spacing,
        }
    }

    /// A grid point in world coordinates.
    #[inline]
    pub fn point_to_world(&self, p: DVec3) -> DVec3 {
        match &self.linear {
            Some(l) => self.origin + l.m * p,
            None => self.origin + p * self.spacing,
        }
    }

    /// A grid direction in world coordinates, in f32 (for a ray's facing normal).
    #[inline]
    pub fn dir_to_world(&self, d: Vec3) -> Vec3 {
        match &self.linear {
            Some(l) => l.m.as_mat3() * d,
            None => d * self.spacing.as_vec3(),
        }
    }

    /// A gradient in grid units as a world gradient: `∂/∂x_world = ∂/∂x_grid / spacing` (`M⁻ᵀ`
    /// in general), in f32 as the normals take it. Not normalised.
    #[inline]
    pub fn gradient_to_world(&self, g: Vec3) -> Vec3 {
        match &self.linear {
            Some(l) => l.inv_t * g,
            None => g / self.spacing.as_vec3(),
        }
    }

    /// [`Frame::gradient_to_world`] in f64 (the reference's normals).
    #[inline]
    pub fn gradient_to_world_f64(&self, g: DVec3) -> DVec3 {
        match &self.linear {
            Some(l) => l.inv.transpose() * g,
            None => g / self.spacing,
        }
    }

    /// [`Frame::gradient_to_world`] on lanes, bit for bit.
    #[inline]
    pub fn gradient_to_world8(&self, g: [F8; 3]) -> [F8; 3] {
        match &self.linear {
            Some(l) => {
                let m = l.inv_t;
                // Row a of M⁻ᵀ times g, in the order glam's Mat3 * Vec3 sums (by columns).
                [0, 1, 2].map(|a| {
                    g[0] * splat(m.x_axis[a])
                        + g[1] * splat(m.y_axis[a])
                        + g[2] * splat(m.z_axis[a])
                })
            }
            None => {
                let s = self.spacing.as_vec3();
                [0, 1, 2].map(|a| g[a] / splat(s[a]))
            }
        }
    }

    /// How the primary rays take unit world directions on lanes to grid directions (f32, as
    /// they are made).
    #[inline]
    pub fn dir_to_grid_lanes(&self) -> DirToGrid {
        match &self.linear {
            Some(l) => DirToGrid::Matrix(l.inv.as_mat3()),
            None => DirToGrid::Factors(self.spacing.recip().as_vec3()),
        }
    }

    /// The outward unit world normal of the grid box face along `axis` that a grid-space ray
    /// with direction `dir` enters through. An axis-aligned frame keeps the face's grid normal
    /// (`±` the axis), exactly; another has it through `M⁻ᵀ`.
    #[inline]
    pub fn entry_face_normal(&self, dir: Vec3, axis: usize) -> Vec3 {
        let mut n = Vec3::ZERO;
        n[axis] = if dir[axis] > 0.0 { -1.0 } else { 1.0 };
        match &self.linear {
            Some(l) => (l.inv_t * n).normalize(),
            None => n,
        }
    }

    /// The shortest node spacing: a length below every voxel's edges (and, for a sheared frame,
    /// below the distance between neighbouring node planes).
    pub fn min_voxel(&self) -> f64 {
        match &self.linear {
            // Row a of M⁻¹ is the normal of the planes of constant index a, over their spacing.
            Some(l) => (0..3)
                .map(|a| 1.0 / l.inv.row(a).length())
                .fold(f64::INFINITY, f64::min),
            None => self.spacing.min_element(),
        }
    }

    /// The length of a world displacement measured in voxels: `|d / spacing|`.
    pub fn voxels(&self, d_world: DVec3) -> f64 {
        self.dir_to_grid(d_world).length()
    }
}

/// Unit world directions to grid directions, on lanes.
#[derive(Clone, Copy, Debug)]
pub enum DirToGrid {
    /// Axis-aligned: `d_grid = d_world * factor`, per axis.
    Factors(Vec3),
    /// `d_grid = M⁻¹ d_world`.
    Matrix(Mat3),
}

impl DirToGrid {
    #[inline]
    pub fn apply(&self, d: [F8; 3]) -> [F8; 3] {
        match self {
            DirToGrid::Factors(f) => [0, 1, 2].map(|a| d[a] * splat(f[a])),
            DirToGrid::Matrix(m) => [0, 1, 2].map(|a| {
                d[0] * splat(m.x_axis[a]) + d[1] * splat(m.y_axis[a]) + d[2] * splat(m.z_axis[a])
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sheared() -> Frame {
        let axes = [
            DVec3::new(0.6, 0.8, 0.0),
            DVec3::new(-0.8, 0.6, 0.3) * 1.25,
            DVec3::new(0.1, 0.0, 0.75),
        ];
        Frame::affine(DVec3::new(5.0, -2.0, 1.0), axes).unwrap()
    }

    #[test]
    fn axis_aligned_axes_make_the_plain_frame() {
        let axes = [DVec3::X * 0.5, DVec3::Y * 2.0, DVec3::Z * 3.0];
        let f = Frame::affine(DVec3::ONE, axes).unwrap();
        assert_eq!(f, Frame::new(DVec3::ONE, DVec3::new(0.5, 2.0, 3.0)));
        assert!(f.is_axis_aligned());
        // A flipped axis is not: the reader reorders those samples instead.
        assert!(
            !Frame::affine(DVec3::ONE, [-DVec3::X, DVec3::Y, DVec3::Z])
                .unwrap()
                .is_axis_aligned()
        );
        assert!(Frame::affine(DVec3::ZERO, [DVec3::X, DVec3::X, DVec3::Z]).is_none());
    }

    #[test]
    fn an_affine_frame_maps_points_directions_and_gradients_consistently() {
        let f = sheared();
        let g = DVec3::new(3.0, 4.5, -2.0);
        let w = f.point_to_world(g);
        assert!((f.point_to_grid(w) - g).length() < 1e-12);
        let d = DVec3::new(0.3, -1.0, 2.0);
        assert!((f.point_to_world(g + f.dir_to_grid(d)) - (w + d)).length() < 1e-12);
        // A linear field's world gradient: f(p) = a · grid(p) has ∇ = M⁻ᵀ a.
        let a = DVec3::new(1.0, -2.0, 0.5);
        let grad = f.gradient_to_world_f64(a);
        let h = 1e-6;
        for axis in 0..3 {
            let mut e = DVec3::ZERO;
            e[axis] = h;
            let diff = (a.dot(f.point_to_grid(w + e)) - a.dot(f.point_to_grid(w - e))) / (2.0 * h);
            assert!(
                (diff - grad[axis]).abs() < 1e-6,
                "axis {axis}: {diff} vs {}",
                grad[axis]
            );
        }
        // The box face normal is the world normal of the grid's face plane.
        let n = f.entry_face_normal(Vec3::new(1.0, 0.0, 0.0), 0).as_dvec3();
        let (u, v) = (f.matrix().y_axis, f.matrix().z_axis);
        assert!(n.dot(u).abs() < 1e-6 && n.dot(v).abs() < 1e-6 && n.dot(f.matrix().x_axis) < 0.0);
        assert!(f.min_voxel() > 0.0 && f.min_voxel() <= f.spacing.min_element());
    }

    #[test]
    fn lane_gradients_and_directions_are_the_scalar_ones_bit_for_bit() {
        for f in [
            sheared(),
            Frame::new(DVec3::ZERO, DVec3::new(0.5, 1.25, 3.0)),
        ] {
            let g: [Vec3; 8] = std::array::from_fn(|l| {
                Vec3::new(l as f32 - 3.5, 0.25 * l as f32, 1.0 / (l as f32 + 1.0))
            });
            let lanes = [0, 1, 2].map(|a| F8::from(g.map(|v| v[a])));
            let out = f.gradient_to_world8(lanes).map(|x| x.to_array());
            let dirs = f.dir_to_grid_lanes().apply(lanes).map(|x| x.to_array());
            for (l, v) in g.iter().enumerate() {
                let want = f.gradient_to_world(*v);
                assert_eq!(
                    [out[0][l], out[1][l], out[2][l]],
                    want.to_array(),
                    "lane {l}"
                );
                let want = match f.dir_to_grid_lanes() {
                    DirToGrid::Factors(k) => *v * k,
                    DirToGrid::Matrix(m) => m * *v,
                };
                assert_eq!(
                    [dirs[0][l], dirs[1][l], dirs[2][l]],
                    want.to_array(),
                    "lane {l}"
                );
            }
        }
    }
}
