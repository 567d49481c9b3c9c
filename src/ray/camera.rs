//! The pinhole camera of SPEC 3, equal to unprojecting pixel centres through gluLookAt,
//! gluPerspective and the viewport transform.

use glam::DVec3;

use super::Ray;
use crate::field::Grid;
use crate::scene::{CameraSpec, Light};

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

    /// The default light: white, above and to the left of the eye.
    pub fn default_light(&self, target: DVec3) -> Light {
        let dist = (target - self.eye).length();
        Light {
            position: self.eye + (self.up * 0.8 - self.right * 0.6) * dist,
            color: glam::Vec3::ONE,
        }
    }
}
