//! The five primitives of SPEC 2 as exact signed Euclidean distances, negative inside, in world
//! coordinates and in f64 (sampled to f32 at the nodes). Exactness matters twice: the surface
//! is the true one up to trilinear interpolation, and a distance is 1-Lipschitz, which lets
//! the cell builder skip whole cells far from the surface without sampling them.

use glam::DVec3;

#[derive(Clone, Debug, PartialEq)]
pub enum Primitive {
    Sphere {
        center: DVec3,
        radius: f64,
    },
    /// Axis-aligned box.
    Box {
        min: DVec3,
        max: DVec3,
    },
    /// `center` is the middle of the axis; `axis` is unit length; `height: None` is infinite.
    Cylinder {
        center: DVec3,
        axis: DVec3,
        radius: f64,
        height: Option<f64>,
    },
    /// `normal` is unit length; inside is the side it points away from.
    Plane {
        point: DVec3,
        normal: DVec3,
    },
    /// `axis` is unit length.
    Torus {
        center: DVec3,
        axis: DVec3,
        major: f64,
        minor: f64,
    },
}

impl Primitive {
    pub fn distance(&self, p: DVec3) -> f64 {
        match *self {
            Primitive::Sphere { center, radius } => (p - center).length() - radius,
            Primitive::Box { min, max } => {
                let centre = (min + max) * 0.5;
                let half = (max - min) * 0.5;
                let q = (p - centre).abs() - half;
                q.max(DVec3::ZERO).length() + q.max_element().min(0.0)
            }
            Primitive::Cylinder {
                center,
                axis,
                radius,
                height,
            } => {
                let (h, r) = along_axis(p, center, axis);
                let radial = r - radius;
                match height {
                    None => radial,
                    Some(height) => {
                        let cap = h.abs() - height * 0.5;
                        let outside = glam::DVec2::new(radial.max(0.0), cap.max(0.0)).length();
                        outside + radial.max(cap).min(0.0)
                    }
                }
            }
            Primitive::Plane { point, normal } => (p - point).dot(normal),
            Primitive::Torus {
                center,
                axis,
                major,
                minor,
            } => {
                let (h, radial) = along_axis(p, center, axis);
                glam::DVec2::new(radial - major, h).length() - minor
            }
        }
    }

    pub fn kind(&self) -> &'static str {
        match self {
            Primitive::Sphere { .. } => "sphere",
            Primitive::Box { .. } => "box",
            Primitive::Cylinder { .. } => "cylinder",
            Primitive::Plane { .. } => "plane",
            Primitive::Torus { .. } => "torus",
        }
    }
}

/// Where `p` is against the unit `axis` through `center`: its signed height along the axis and
/// its distance from it (the cylinder's and the torus's two coordinates).
fn along_axis(p: DVec3, center: DVec3, axis: DVec3) -> (f64, f64) {
    let v = p - center;
    let h = v.dot(axis);
    (h, (v - axis * h).length())
}
