//! The pinhole camera of SPEC 3, equal to unprojecting pixel centres through gluLookAt,
//! gluPerspective and the viewport transform.

use glam::DVec3;

use super::Ray;
use crate::field::Grid;
use crate::scene::{CameraSpec, Light};

/// Pixels in columns `x0..x1` and rows `y0..y1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRect {
    pub x0: u32,
    pub x1: u32,
    pub y0: u32,
    pub y1: u32,
}

impl PixelRect {
    /// Every pixel of a `width × height` image.
    pub fn whole(width: u32, height: u32) -> PixelRect {
        PixelRect {
            x0: 0,
            x1: width,
            y0: 0,
            y1: height,
        }
    }

    /// Whether any pixel of columns `x0..x1`, rows `y0..y1` is in the rectangle.
    #[inline]
    pub fn meets(&self, x0: u32, x1: u32, y0: u32, y1: u32) -> bool {
        x0 < self.x1 && self.x0 < x1 && y0 < self.y1 && self.y0 < y1
    }
}

#[derive(Clone, Debug)]
pub struct Camera {
    pub eye: DVec3,
    pub forward: DVec3,
    pub right: DVec3,
    pub up: DVec3,
    /// tan(fov_y / 2).
    pub tan_half: f64,
    pub width: u32,
    pub height: u32,
}

/// Direction from the grid centre to the default eye: above, to the right, in front.
const DEFAULT_VIEW: DVec3 = DVec3::new(0.9, 0.7, 1.3);

impl Camera {
    pub fn new(spec: &CameraSpec, width: u32, height: u32) -> Camera {
        let forward = (spec.target - spec.eye).normalize();
        let right = forward.cross(spec.up).normalize();
        let up = right.cross(forward);
        Camera {
            eye: spec.eye,
            forward,
            right,
            up,
            tan_half: (spec.fov_y.to_radians() * 0.5).tan(),
            width,
            height,
        }
    }

    /// A camera that frames the grid's world box: the bounding sphere fills the view.
    pub fn framing(grid: &Grid, fov_y: f64) -> CameraSpec {
        let lo = grid.world_min();
        let hi = grid.world_max();
        let centre = (lo + hi) * 0.5;
        let radius = (hi - lo).length() * 0.5;
        let dist = radius / (fov_y.to_radians() * 0.5).sin() * 1.02;
        CameraSpec {
            eye: centre + DEFAULT_VIEW.normalize() * dist,
            target: centre,
            up: DVec3::Y,
            fov_y,
        }
    }

    /// The primary ray through the centre of pixel (col, row), row 0 at the top.
    #[inline]
    pub fn ray(&self, col: u32, row: u32) -> Ray {
        let aspect = self.width as f64 / self.height as f64;
        let x = (2.0 * (col as f64 + 0.5) / self.width as f64 - 1.0) * self.tan_half * aspect;
        let y = (1.0 - 2.0 * (row as f64 + 0.5) / self.height as f64) * self.tan_half;
        Ray {
            origin: self.eye,
            dir: (self.forward + x * self.right + y * self.up).normalize(),
        }
    }

    /// The pixels whose primary rays can meet the world box `[lo, hi]`: the pixel rectangle
    /// around the box's corners projected onto the image plane, widened by two pixels (far
    /// more than the rounding of any ray's direction). Every pixel where the box reaches the
    /// eye's plane or behind it; none for a box that is not finite (an empty one).
    pub fn box_pixels(&self, lo: DVec3, hi: DVec3) -> PixelRect {
        let (w, h) = (self.width, self.height);
        let all = PixelRect::whole(w, h);
        if !(lo.is_finite() && hi.is_finite()) {
            return PixelRect { x1: 0, ..all };
        }
        let (mut x_lo, mut x_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut y_lo, mut y_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..8 {
            let pick = |a: usize| if k & (1 << a) == 0 { lo[a] } else { hi[a] };
            let v = DVec3::new(pick(0), pick(1), pick(2)) - self.eye;
            let z = v.dot(self.forward);
            // The plane through the eye is where a projection stops holding: a corner on it
            // or behind it may be seen at any angle.
            if z.is_nan() || z <= 1e-9 * v.length() {
                return all;
            }
            let (x, y) = (v.dot(self.right) / z, v.dot(self.up) / z);
            (x_lo, x_hi) = (x_lo.min(x), x_hi.max(x));
            (y_lo, y_hi) = (y_lo.min(y), y_hi.max(y));
        }
        // Pixel (col, row) looks through image-plane point (x, y) (see `ray`); invert that
        // for the columns and rows of the box's extremes, two pixels out.
        let aspect = w as f64 / h as f64;
        let col = |x: f64| (x / (self.tan_half * aspect) + 1.0) * 0.5 * w as f64 - 0.5;
        let row = |y: f64| (1.0 - y / self.tan_half) * 0.5 * h as f64 - 0.5;
        let range = |a: f64, b: f64, n: u32| {
            let (a, b) = ((a - 2.0).floor(), (b + 2.0).ceil());
            if n == 0 || b < 0.0 || a > (n - 1) as f64 || a.is_nan() || b.is_nan() {
                return (0, 0);
            }
            (a.max(0.0) as u32, (b.min((n - 1) as f64) as u32) + 1)
        };
        let (x0, x1) = range(col(x_lo), col(x_hi), w);
        let (y0, y1) = range(row(y_hi), row(y_lo), h);
        PixelRect { x0, x1, y0, y1 }
    }

    /// The default light: white, above and to the left of the eye.
    pub fn default_light(&self, target: DVec3) -> Light {
        let dist = (target - self.eye).length();
        Light {
            position: self.eye + (self.up * 0.8 - self.right * 0.6) * dist,
            color: glam::Vec3::ONE,
        }
    }
}
