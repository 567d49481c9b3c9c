//! The shape of a scene document (SPEC 2), as serde reads it: every table refuses keys it does
//! not know, and every value of a fixed set of words (`inside`, `endian`, `type`) is an enum,
//! so that serde names what it expected. What a type cannot say (exactly one source per field,
//! positive sizes, finite numbers) is checked by `file` once the document is read.

use std::collections::BTreeMap;

use glam::DVec3;
use serde::Deserialize;
use toml::Spanned;

use crate::field::volume::SampleType;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Doc {
    pub csg: Option<Spanned<String>>,
    pub grid: Option<Spanned<GridDoc>>,
    pub fields: Option<Spanned<BTreeMap<String, Spanned<FieldDoc>>>>,
    pub camera: Option<Spanned<CameraDoc>>,
    pub light: Option<Vec<Spanned<LightDoc>>>,
    pub material: Option<Spanned<MaterialDoc>>,
}

#[derive(Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a table with dims (and origin, spacing, cell)"
)]
pub struct GridDoc {
    pub dims: [i64; 3],
    pub origin: Option<[f64; 3]>,
    pub spacing: Option<SpacingDoc>,
    pub cell: Option<i64>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(untagged, expecting = "a number or three numbers")]
pub enum SpacingDoc {
    One(f64),
    Three([f64; 3]),
}

impl SpacingDoc {
    pub fn vec(self) -> DVec3 {
        match self {
            SpacingDoc::One(s) => DVec3::splat(s),
            SpacingDoc::Three(s) => DVec3::from_array(s),
        }
    }
}

/// Which side of the isovalue is inside the solid.
#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Inside {
    Below,
    Above,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Endian {
    Little,
    Big,
}

/// One field. Its source is one of the first seven keys, the rest say how to read a file or
/// mesh; serde cannot say "exactly one of these" in a table that also refuses unknown keys, so
/// [`FieldDoc::source`] does, in one place.
#[derive(Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a table with one source (sphere, box, ..., file, mesh)"
)]
pub struct FieldDoc {
    pub sphere: Option<SphereDoc>,
    #[serde(rename = "box")]
    pub aabb: Option<BoxDoc>,
    pub cylinder: Option<CylinderDoc>,
    pub plane: Option<PlaneDoc>,
    pub torus: Option<TorusDoc>,
    pub file: Option<String>,
    pub mesh: Option<String>,
    pub iso: Option<f64>,
    pub inside: Option<Inside>,
    pub dims: Option<[i64; 3]>,
    #[serde(rename = "type")]
    pub sample_type: Option<SampleType>,
    pub endian: Option<Endian>,
    pub offset: Option<i64>,
    pub spacing: Option<SpacingDoc>,
    pub resolution: Option<i64>,
    pub band: Option<f64>,
    /// The grid to read from a `.vdb` file (OpenVDB's grid name).
    pub grid: Option<String>,
    /// The series to read from a directory of DICOM files (its `SeriesInstanceUID`).
    pub series: Option<String>,
}

/// Where a field's values come from.
pub enum SourceDoc<'a> {
    Primitive(PrimitiveDoc<'a>),
    File(&'a str),
    Mesh(&'a str),
}

pub enum PrimitiveDoc<'a> {
    Sphere(&'a SphereDoc),
    Box(&'a BoxDoc),
    Cylinder(&'a CylinderDoc),
    Plane(&'a PlaneDoc),
    Torus(&'a TorusDoc),
}

/// The source keys, for the message when a field has none or several.
pub const SOURCE_KEYS: &str = "sphere, box, cylinder, plane, torus, file, mesh";

/// The keys that say how to read a file or a mesh, in the order they are reported.
pub const LAYOUT_KEYS: [&str; 9] = [
    "dims",
    "type",
    "endian",
    "offset",
    "spacing",
    "resolution",
    "band",
    "grid",
    "series",
];

impl FieldDoc {
    /// The field's one source, or how many it names if that is not one.
    pub fn source(&self) -> std::result::Result<SourceDoc<'_>, usize> {
        use PrimitiveDoc as P;
        let all = [
            self.sphere
                .as_ref()
                .map(|d| SourceDoc::Primitive(P::Sphere(d))),
            self.aabb.as_ref().map(|d| SourceDoc::Primitive(P::Box(d))),
            self.cylinder
                .as_ref()
                .map(|d| SourceDoc::Primitive(P::Cylinder(d))),
            self.plane
                .as_ref()
                .map(|d| SourceDoc::Primitive(P::Plane(d))),
            self.torus
                .as_ref()
                .map(|d| SourceDoc::Primitive(P::Torus(d))),
            self.file.as_deref().map(SourceDoc::File),
            self.mesh.as_deref().map(SourceDoc::Mesh),
        ];
        let mut named = all.into_iter().flatten();
        match (named.next(), named.count()) {
            (Some(source), 0) => Ok(source),
            (first, rest) => Err(usize::from(first.is_some()) + rest),
        }
    }

    /// The first of the layout keys `names` that the field sets, if any.
    pub fn layout_key(&self, names: &[&'static str]) -> Option<&'static str> {
        let set = [
            self.dims.is_some(),
            self.sample_type.is_some(),
            self.endian.is_some(),
            self.offset.is_some(),
            self.spacing.is_some(),
            self.resolution.is_some(),
            self.band.is_some(),
            self.grid.is_some(),
            self.series.is_some(),
        ];
        LAYOUT_KEYS
            .into_iter()
            .zip(set)
            .find(|&(k, present)| present && names.contains(&k))
            .map(|(k, _)| k)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, expecting = "a table with center and radius")]
pub struct SphereDoc {
    pub center: [f64; 3],
    pub radius: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, expecting = "a table with min and max")]
pub struct BoxDoc {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

#[derive(Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a table with center, axis, radius (and height)"
)]
pub struct CylinderDoc {
    pub center: [f64; 3],
    pub axis: [f64; 3],
    pub radius: f64,
    pub height: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, expecting = "a table with point and normal")]
pub struct PlaneDoc {
    pub point: [f64; 3],
    pub normal: [f64; 3],
}

#[derive(Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a table with center, axis, major and minor"
)]
pub struct TorusDoc {
    pub center: [f64; 3],
    pub axis: [f64; 3],
    pub major: f64,
    pub minor: f64,
}

#[derive(Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a table with eye and target (and up, fov_y)"
)]
pub struct CameraDoc {
    pub eye: [f64; 3],
    pub target: [f64; 3],
    pub up: Option<[f64; 3]>,
    pub fov_y: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, expecting = "a table with position (and color)")]
pub struct LightDoc {
    pub position: [f64; 3],
    pub color: Option<[f64; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, expecting = "a table of material values")]
pub struct MaterialDoc {
    pub color: Option<[f64; 3]>,
    pub ambient: Option<f64>,
    pub diffuse: Option<f64>,
    pub specular: Option<f64>,
    pub shininess: Option<f64>,
}
