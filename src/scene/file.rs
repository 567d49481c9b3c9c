//! The TOML scene format (SPEC 2). Serde reads the document's shape (unknown keys are refused
//! by name); this module checks what serde cannot: exactly one source per field, positive
//! sizes, finite numbers, CSG names. Every error carries the file and the line of its key.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;

use glam::{DVec3, UVec3, Vec3};
use serde::Deserialize;
use toml::Spanned;

use super::{CameraSpec, Light, LoadLimits, Material, Scene};
use crate::csg::{Expr, MAX_STACK, Op};
use crate::error::{Error, Result};
use crate::field::mesh::{self, MeshField, MeshSdf, TriMesh};
use crate::field::volume::{RawLayout, SampleType};
use crate::field::{Field, Grid, MAX_DIM, Primitive, Source, Vdb, Volume, nrrd};
use crate::field::{Frame, MAX_CELL};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Doc {
    csg: Option<Spanned<String>>,
    grid: Option<Spanned<GridDoc>>,
    fields: Option<Spanned<BTreeMap<String, Spanned<FieldDoc>>>>,
    camera: Option<Spanned<CameraDoc>>,
    light: Option<Vec<Spanned<LightDoc>>>,
    material: Option<Spanned<MaterialDoc>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GridDoc {
    dims: [i64; 3],
    origin: Option<[f64; 3]>,
    spacing: Option<SpacingDoc>,
    cell: Option<i64>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(untagged)]
enum SpacingDoc {
    One(f64),
    Three([f64; 3]),
}

impl SpacingDoc {
    fn vec(self) -> DVec3 {
        match self {
            SpacingDoc::One(s) => DVec3::splat(s),
            SpacingDoc::Three(s) => DVec3::from_array(s),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FieldDoc {
    sphere: Option<SphereDoc>,
    #[serde(rename = "box")]
    aabb: Option<BoxDoc>,
    cylinder: Option<CylinderDoc>,
    plane: Option<PlaneDoc>,
    torus: Option<TorusDoc>,
    file: Option<String>,
    mesh: Option<String>,
    iso: Option<f64>,
    inside: Option<String>,
    dims: Option<[i64; 3]>,
    #[serde(rename = "type")]
    sample_type: Option<String>,
    endian: Option<String>,
    offset: Option<i64>,
    spacing: Option<SpacingDoc>,
    resolution: Option<i64>,
    band: Option<f64>,
    /// The grid to read from a `.vdb` file (OpenVDB's grid name).
    grid: Option<String>,
}

impl FieldDoc {
    /// The first of the layout keys `names` that the field sets, if any.
    fn layout_key(&self, names: &[&'static str]) -> Option<&'static str> {
        let set = [
            ("dims", self.dims.is_some()),
            ("type", self.sample_type.is_some()),
            ("endian", self.endian.is_some()),
            ("offset", self.offset.is_some()),
            ("spacing", self.spacing.is_some()),
            ("resolution", self.resolution.is_some()),
            ("band", self.band.is_some()),
            ("grid", self.grid.is_some()),
        ];
        set.into_iter()
            .find(|&(k, present)| present && names.contains(&k))
            .map(|(k, _)| k)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SphereDoc {
    center: [f64; 3],
    radius: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BoxDoc {
    min: [f64; 3],
    max: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CylinderDoc {
    center: [f64; 3],
    axis: [f64; 3],
    radius: f64,
    height: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlaneDoc {
    point: [f64; 3],
    normal: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TorusDoc {
    center: [f64; 3],
    axis: [f64; 3],
    major: f64,
    minor: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraDoc {
    eye: [f64; 3],
    target: [f64; 3],
    up: Option<[f64; 3]>,
    fov_y: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LightDoc {
    position: [f64; 3],
    color: Option<[f64; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialDoc {
    color: Option<[f64; 3]>,
    ambient: Option<f64>,
    diffuse: Option<f64>,
    specular: Option<f64>,
    shininess: Option<f64>,
}

/// Turns byte spans into line numbers and errors into values that name the file.
struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    fn line(&self, span: Range<usize>) -> usize {
        let at = span.start.min(self.text.len());
        // Bytes, not a str slice: a span need not fall on a character boundary.
        self.text.as_bytes()[..at]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }

    fn err(&self, span: Range<usize>, msg: impl Into<String>) -> Error {
        Error::scene(self.file, Some(self.line(span)), msg)
    }
}

pub fn parse(text: &str, file: &str, dir: &Path, limits: &LoadLimits) -> Result<Scene> {
    let cx = Ctx { file, text };
    let doc: Doc = toml::from_str(text).map_err(|e| {
        let msg = e.message().trim().replace('\n', " ");
        match e.span() {
            Some(span) => cx.err(span, msg),
            None => Error::scene(file, None, msg),
        }
    })?;

    let Some(fields_doc) = doc.fields else {
        return Err(Error::scene(
            file,
            None,
            "no [fields] table: a scene needs at least one field",
        ));
    };
    let fields_span = fields_doc.span();
    let fields_doc = fields_doc.into_inner();
    if fields_doc.is_empty() {
        return Err(cx.err(
            fields_span,
            "[fields] is empty: a scene needs at least one field",
        ));
    }
    if fields_doc.len() > Op::MAX_SLOTS {
        return Err(cx.err(fields_span, format!("more than {} fields", Op::MAX_SLOTS)));
    }

    // The grid: from [grid], or from the file fields, which must agree.
    let mut grid = match &doc.grid {
        Some(g) => Some(grid_from_doc(&cx, g)?),
        None => None,
    };

    // Fields in name order; a mesh waits for the grid, which may be fitted around it.
    let mut parsed: Vec<Parsed> = Vec::with_capacity(fields_doc.len());
    for (name, fd) in &fields_doc {
        let span = fd.span();
        let key = |k: &str| format!("fields.{name}.{k}");
        let fd = fd.get_ref();
        let sources = [
            fd.sphere.is_some(),
            fd.aabb.is_some(),
            fd.cylinder.is_some(),
            fd.plane.is_some(),
            fd.torus.is_some(),
            fd.file.is_some(),
            fd.mesh.is_some(),
        ]
        .iter()
        .filter(|&&b| b)
        .count();
        if sources != 1 {
            return Err(cx.err(
                span.clone(),
                format!(
                    "fields.{name}: needs exactly one of sphere, box, cylinder, plane, torus, file, mesh; found {sources}"
                ),
            ));
        }
        let inside_above = match fd.inside.as_deref() {
            None | Some("below") => false,
            Some("above") => true,
            Some(other) => {
                return Err(cx.err(
                    span,
                    format!(
                        "{}: expected \"below\" or \"above\", found \"{other}\"",
                        key("inside")
                    ),
                ));
            }
        };
        let iso = fd.iso.unwrap_or(0.0);
        finite(&cx, &span, &key("iso"), &[iso])?;
        let source = if let Some(path) = &fd.file {
            if let Some(k) = fd.layout_key(&["resolution", "band"]) {
                return Err(cx.err(
                    span.clone(),
                    format!("{}: only mesh fields take this key", key(k)),
                ));
            }
            let (source, vgrid) = read_file_field(&cx, &span, name, fd, &dir.join(path), limits)?;
            match &grid {
                None => grid = Some(vgrid),
                Some(g) if g.dims != vgrid.dims => {
                    return Err(cx.err(
                        span,
                        format!(
                            "fields.{name}: the file has dims {:?}, the scene grid {:?}; they must agree",
                            vgrid.dims.to_array(),
                            g.dims.to_array()
                        ),
                    ));
                }
                Some(g) if g.frame != vgrid.frame => {
                    // A file keeps its own geometry (SPEC 2); [grid] may restate it, or leave
                    // origin and spacing out, but not contradict it.
                    let stated = doc.grid.as_ref().map(|d| {
                        let d = d.get_ref();
                        d.origin.is_some() || d.spacing.is_some()
                    });
                    if parsed.iter().any(|p| {
                        matches!(
                            p,
                            Parsed::Ready(Field {
                                source: Source::Volume(_) | Source::Vdb(_),
                                ..
                            })
                        )
                    }) || stated == Some(true)
                    {
                        return Err(cx.err(
                            span,
                            format!(
                                "fields.{name}: the file's origin {:?} and spacing {:?} differ from the scene grid's {:?} and {:?}",
                                vgrid.frame.origin.to_array(),
                                vgrid.frame.spacing.to_array(),
                                g.frame.origin.to_array(),
                                g.frame.spacing.to_array()
                            ),
                        ));
                    }
                    let cell = g.cell;
                    grid = Some(Grid { cell, ..vgrid });
                }
                Some(_) => {}
            }
            source
        } else if let Some(path) = &fd.mesh {
            parsed.push(Parsed::Mesh(read_mesh_field(
                &cx,
                &span,
                name,
                fd,
                &dir.join(path),
                limits,
            )?));
            continue;
        } else {
            if let Some(k) = fd.layout_key(&[
                "dims",
                "type",
                "endian",
                "offset",
                "spacing",
                "resolution",
                "band",
                "grid",
            ]) {
                return Err(cx.err(
                    span.clone(),
                    format!("{}: only file or mesh fields take this key", key(k)),
                ));
            }
            Source::Primitive(primitive(&cx, &span, name, fd)?)
        };
        parsed.push(Parsed::Ready(Field {
            name: name.clone(),
            source,
            iso,
            inside_above,
        }));
    }

    let meshes: Vec<&PendingMesh> = parsed
        .iter()
        .filter_map(|p| match p {
            Parsed::Mesh(m) => Some(m),
            Parsed::Ready(_) => None,
        })
        .collect();
    let grid = match grid {
        Some(g) => {
            // A mesh is sampled on a grid that something else defines: its resolution would
            // be silently ignored, so it is refused.
            if let Some(m) = meshes.iter().find(|m| m.resolution.is_some()) {
                return Err(cx.err(
                    m.span.clone(),
                    format!(
                        "fields.{}.resolution: the scene grid comes from [grid] or a file field, and the mesh is sampled on it; remove resolution",
                        m.name
                    ),
                ));
            }
            g
        }
        None if !meshes.is_empty() => fitted_grid(&cx, &meshes)?,
        None => {
            return Err(Error::scene(
                file,
                None,
                "no [grid] table, and no file or mesh field defines the grid",
            ));
        }
    };
    let mut fields = Vec::with_capacity(parsed.len());
    for p in parsed {
        fields.push(match p {
            Parsed::Ready(f) => f,
            Parsed::Mesh(m) => {
                let sdf =
                    MeshSdf::build(&m.mesh, &grid, m.band, limits.max_memory).map_err(|e| {
                        cx.err(
                            m.span.clone(),
                            format!("fields.{}.mesh: {}: {e}", m.name, m.path.display()),
                        )
                    })?;
                Field {
                    name: m.name,
                    source: Source::Mesh(MeshField {
                        path: m.path.display().to_string(),
                        vertices: m.mesh.vertices.len(),
                        band_voxels: m.band,
                        sdf: std::sync::Arc::new(sdf),
                    }),
                    iso: m.iso,
                    inside_above: m.inside_above,
                }
            }
        });
    }

    let names: Vec<String> = fields.iter().map(|f| f.name.clone()).collect();
    let csg = match &doc.csg {
        None => Expr::union_of(fields.len()),
        Some(src) => Expr::parse(src.get_ref(), &names).map_err(|e| {
            cx.err(
                src.span(),
                format!("csg: {} (at character {})", e.msg, e.at + 1),
            )
        })?,
    };
    debug_assert!(csg.stack_depth() <= MAX_STACK);

    let camera = match &doc.camera {
        None => None,
        Some(c) => Some(camera(&cx, c)?),
    };
    let mut lights = vec![];
    for l in doc.light.iter().flatten() {
        let span = l.span();
        let l = l.get_ref();
        finite(&cx, &span, "light.position", &l.position)?;
        let color = l.color.unwrap_or([1.0; 3]);
        finite(&cx, &span, "light.color", &color)?;
        if color.iter().any(|&c| c < 0.0) {
            return Err(cx.err(span, "light.color: components must not be negative"));
        }
        lights.push(Light {
            position: DVec3::from_array(l.position),
            color: DVec3::from_array(color).as_vec3(),
        });
    }
    let material = match &doc.material {
        None => Material::default(),
        Some(m) => material(&cx, m)?,
    };

    Ok(Scene {
        name: file.to_string(),
        grid,
        fields,
        csg,
        camera,
        lights,
        material,
    })
}

fn finite(cx: &Ctx, span: &Range<usize>, key: &str, v: &[f64]) -> Result<()> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(cx.err(span.clone(), format!("{key}: expected finite numbers")))
    }
}

fn positive(cx: &Ctx, span: &Range<usize>, key: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(cx.err(
            span.clone(),
            format!("{key}: expected a positive number, found {v}"),
        ))
    }
}

fn unit(cx: &Ctx, span: &Range<usize>, key: &str, v: [f64; 3]) -> Result<DVec3> {
    finite(cx, span, key, &v)?;
    let v = DVec3::from_array(v);
    let len = v.length();
    if !(len > 1e-12 && len.is_finite()) {
        return Err(cx.err(span.clone(), format!("{key}: expected a non-zero vector")));
    }
    Ok(v / len)
}

fn dims(cx: &Ctx, span: &Range<usize>, key: &str, d: [i64; 3]) -> Result<UVec3> {
    if d.iter().any(|&n| n < 2 || n > MAX_DIM as i64) {
        return Err(cx.err(
            span.clone(),
            format!("{key}: each dimension must be from 2 to {MAX_DIM} nodes, found {d:?}"),
        ));
    }
    Ok(UVec3::new(d[0] as u32, d[1] as u32, d[2] as u32))
}

fn spacing(cx: &Ctx, span: &Range<usize>, key: &str, s: Option<SpacingDoc>) -> Result<DVec3> {
    let s = s.map(SpacingDoc::vec).unwrap_or(DVec3::ONE);
    for c in s.to_array() {
        positive(cx, span, key, c)?;
    }
    Ok(s)
}

fn grid_from_doc(cx: &Ctx, g: &Spanned<GridDoc>) -> Result<Grid> {
    let span = g.span();
    let g = g.get_ref();
    let dims = dims(cx, &span, "grid.dims", g.dims)?;
    let origin = g.origin.unwrap_or([0.0; 3]);
    finite(cx, &span, "grid.origin", &origin)?;
    let spacing = spacing(cx, &span, "grid.spacing", g.spacing)?;
    let cell = g.cell.unwrap_or(4);
    if !(1..=MAX_CELL as i64).contains(&cell) {
        return Err(cx.err(
            span,
            format!("grid.cell: expected 1 to {MAX_CELL} voxels, found {cell}"),
        ));
    }
    Ok(Grid {
        dims,
        frame: Frame::new(DVec3::from_array(origin), spacing),
        cell: cell as u32,
    })
}

fn primitive(cx: &Ctx, span: &Range<usize>, name: &str, fd: &FieldDoc) -> Result<Primitive> {
    let key = |k: &str| format!("fields.{name}.{k}");
    Ok(if let Some(s) = &fd.sphere {
        finite(cx, span, &key("sphere.center"), &s.center)?;
        Primitive::Sphere {
            center: DVec3::from_array(s.center),
            radius: positive(cx, span, &key("sphere.radius"), s.radius)?,
        }
    } else if let Some(b) = &fd.aabb {
        finite(cx, span, &key("box.min"), &b.min)?;
        finite(cx, span, &key("box.max"), &b.max)?;
        if (0..3).any(|i| b.min[i] >= b.max[i]) {
            return Err(cx.err(
                span.clone(),
                format!("{}: min must be below max on every axis", key("box")),
            ));
        }
        Primitive::Box {
            min: DVec3::from_array(b.min),
            max: DVec3::from_array(b.max),
        }
    } else if let Some(c) = &fd.cylinder {
        finite(cx, span, &key("cylinder.center"), &c.center)?;
        Primitive::Cylinder {
            center: DVec3::from_array(c.center),
            axis: unit(cx, span, &key("cylinder.axis"), c.axis)?,
            radius: positive(cx, span, &key("cylinder.radius"), c.radius)?,
            height: match c.height {
                None => None,
                Some(h) => Some(positive(cx, span, &key("cylinder.height"), h)?),
            },
        }
    } else if let Some(p) = &fd.plane {
        finite(cx, span, &key("plane.point"), &p.point)?;
        Primitive::Plane {
            point: DVec3::from_array(p.point),
            normal: unit(cx, span, &key("plane.normal"), p.normal)?,
        }
    } else if let Some(t) = &fd.torus {
        finite(cx, span, &key("torus.center"), &t.center)?;
        Primitive::Torus {
            center: DVec3::from_array(t.center),
            axis: unit(cx, span, &key("torus.axis"), t.axis)?,
            major: positive(cx, span, &key("torus.major"), t.major)?,
            minor: positive(cx, span, &key("torus.minor"), t.minor)?,
        }
    } else {
        unreachable!("exactly one source was checked before")
    })
}

/// A field as read from the scene: ready, or a mesh waiting for the grid.
enum Parsed {
    Ready(Field),
    Mesh(PendingMesh),
}

struct PendingMesh {
    name: String,
    path: std::path::PathBuf,
    span: Range<usize>,
    mesh: TriMesh,
    /// As the scene gave it: only a fitted grid uses it.
    resolution: Option<u32>,
    band: f64,
    iso: f64,
    inside_above: bool,
}

fn read_mesh_field(
    cx: &Ctx,
    span: &Range<usize>,
    name: &str,
    fd: &FieldDoc,
    path: &Path,
    limits: &LoadLimits,
) -> Result<PendingMesh> {
    let key = |k: &str| format!("fields.{name}.{k}");
    if let Some(k) = fd.layout_key(&["dims", "type", "endian", "offset", "spacing"]) {
        return Err(cx.err(
            span.clone(),
            format!(
                "{}: a mesh field takes only resolution and band besides iso and inside",
                key(k)
            ),
        ));
    }
    let resolution = match fd.resolution {
        None => None,
        Some(r) if (2..=MAX_DIM as i64).contains(&r) => Some(r as u32),
        Some(r) => {
            return Err(cx.err(
                span.clone(),
                format!(
                    "{}: expected 2 to {MAX_DIM} nodes, found {r}",
                    key("resolution")
                ),
            ));
        }
    };
    let band = fd.band.unwrap_or(mesh::DEFAULT_BAND);
    if !(band.is_finite() && (mesh::MIN_BAND..=64.0).contains(&band)) {
        return Err(cx.err(
            span.clone(),
            format!(
                "{}: expected {} to 64 voxels, found {band}",
                key("band"),
                mesh::MIN_BAND
            ),
        ));
    }
    let mesh = TriMesh::read(path, limits.max_memory).map_err(|e| match e {
        Error::Io { path, source } => cx.err(
            span.clone(),
            format!("{}: {}: {source}", key("mesh"), path.display()),
        ),
        other => cx.err(span.clone(), format!("{}: {other}", key("mesh"))),
    })?;
    let inside_above = fd.inside.as_deref() == Some("above");
    Ok(PendingMesh {
        name: name.to_string(),
        path: path.to_path_buf(),
        span: span.clone(),
        mesh,
        resolution,
        band,
        iso: fd.iso.unwrap_or(0.0),
        inside_above,
    })
}

/// The grid fitted around every mesh of a scene that has no other grid: the union of their
/// boxes, the finest resolution and the widest band any of them asks for.
fn fitted_grid(cx: &Ctx, meshes: &[&PendingMesh]) -> Result<Grid> {
    let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
    for m in meshes {
        let (a, b) = m.mesh.bounds();
        lo = lo.min(a);
        hi = hi.max(b);
    }
    let resolution = meshes
        .iter()
        .map(|m| m.resolution.unwrap_or(mesh::DEFAULT_RESOLUTION))
        .max()
        .unwrap_or(mesh::DEFAULT_RESOLUTION);
    let band = meshes.iter().map(|m| m.band).fold(0.0, f64::max);
    mesh::fit_grid(lo, hi, resolution, band).map_err(|e| {
        cx.err(
            meshes[0].span.clone(),
            format!("fields.{}: {e}", meshes[0].name),
        )
    })
}

fn read_file_field(
    cx: &Ctx,
    span: &Range<usize>,
    name: &str,
    fd: &FieldDoc,
    path: &Path,
    limits: &LoadLimits,
) -> Result<(Source, Grid)> {
    let key = |k: &str| format!("fields.{name}.{k}");
    let wrap = |e: Error| match e {
        Error::Io { path, source } => cx.err(
            span.clone(),
            format!("{}: {}: {source}", key("file"), path.display()),
        ),
        other => cx.err(span.clone(), format!("{}: {other}", key("file"))),
    };
    let extension = |x: &str| path.extension().is_some_and(|e| e.eq_ignore_ascii_case(x));
    if extension("vdb") {
        if let Some(k) = fd.layout_key(&["dims", "type", "endian", "offset", "spacing"]) {
            return Err(cx.err(
                span.clone(),
                format!(
                    "{}: a .vdb file carries its own layout and transform; remove this key",
                    key(k)
                ),
            ));
        }
        let vdb = Vdb::read(path, fd.grid.as_deref(), limits.max_memory).map_err(wrap)?;
        let grid = vdb.grid();
        return Ok((Source::Vdb(vdb), grid));
    }
    if let Some(k) = fd.layout_key(&["grid"]) {
        return Err(cx.err(
            span.clone(),
            format!("{}: only .vdb files hold named grids", key(k)),
        ));
    }
    // Formats with a header of their own: dims, type and geometry come from the file.
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let reader: Option<fn(&Path, u64) -> Result<Volume>> = match ext.as_deref() {
        Some("inr") => Some(Volume::read_inr),
        Some("nrrd" | "nhdr") => Some(nrrd::read_nrrd),
        _ => None,
    };
    if let (Some(read), Some(ext)) = (reader, &ext) {
        if let Some(k) = fd.layout_key(&["dims", "type", "endian", "offset", "spacing"]) {
            return Err(cx.err(
                span.clone(),
                format!(
                    "{}: a .{ext} file carries its own layout; remove this key",
                    key(k)
                ),
            ));
        }
        let vol = read(path, limits.max_memory).map_err(wrap)?;
        let grid = Grid {
            dims: vol.dims,
            frame: Frame::new(vol.origin, vol.spacing),
            cell: 4,
        };
        return Ok((Source::Volume(vol), grid));
    }
    let (Some(d), Some(t)) = (fd.dims, fd.sample_type.as_deref()) else {
        return Err(cx.err(
            span.clone(),
            format!(
                "fields.{name}: a raw file needs dims and type (u8, u16, i16, f32) in the field (.inr, .nrrd and .nhdr files carry their own)"
            ),
        ));
    };
    let dims = dims(cx, span, &key("dims"), d)?;
    let Some(sample) = SampleType::parse(t) else {
        return Err(cx.err(
            span.clone(),
            format!(
                "{}: expected u8, u16, i16 or f32, found \"{t}\"",
                key("type")
            ),
        ));
    };
    let big_endian = match fd.endian.as_deref() {
        None | Some("little") => false,
        Some("big") => true,
        Some(other) => {
            return Err(cx.err(
                span.clone(),
                format!(
                    "{}: expected \"little\" or \"big\", found \"{other}\"",
                    key("endian")
                ),
            ));
        }
    };
    let offset = fd.offset.unwrap_or(0);
    if offset < 0 {
        return Err(cx.err(
            span.clone(),
            format!("{}: must not be negative", key("offset")),
        ));
    }
    let spacing = spacing(cx, span, &key("spacing"), fd.spacing)?;
    let layout = RawLayout {
        dims,
        sample,
        big_endian,
        offset: offset as u64,
        spacing,
    };
    let vol = Volume::read_raw(path, &layout, limits.max_memory).map_err(wrap)?;
    let grid = Grid {
        dims,
        frame: Frame::new(vol.origin, vol.spacing),
        cell: 4,
    };
    Ok((Source::Volume(vol), grid))
}

fn camera(cx: &Ctx, c: &Spanned<CameraDoc>) -> Result<CameraSpec> {
    let span = c.span();
    let c = c.get_ref();
    finite(cx, &span, "camera.eye", &c.eye)?;
    finite(cx, &span, "camera.target", &c.target)?;
    let up = c.up.unwrap_or([0.0, 1.0, 0.0]);
    let fov_y = c.fov_y.unwrap_or(40.0);
    let spec = CameraSpec {
        eye: DVec3::from_array(c.eye),
        target: DVec3::from_array(c.target),
        up: DVec3::from_array(up),
        fov_y,
    };
    spec.check()
        .map_err(|msg| cx.err(span, format!("camera: {msg}")))?;
    Ok(spec)
}

impl CameraSpec {
    /// Why the camera cannot make rays, if it cannot.
    pub fn check(&self) -> std::result::Result<(), String> {
        if !(self.eye.is_finite() && self.target.is_finite() && self.up.is_finite()) {
            return Err("eye, target and up must be finite".into());
        }
        if !(self.fov_y > 0.0 && self.fov_y < 180.0) {
            return Err(format!(
                "fov_y must be between 0 and 180 degrees, found {}",
                self.fov_y
            ));
        }
        let forward = self.target - self.eye;
        if forward.length() < 1e-12 {
            return Err("eye and target are the same point".into());
        }
        if forward.normalize().cross(self.up).length() < 1e-9 {
            return Err("up is zero or parallel to the viewing direction".into());
        }
        Ok(())
    }
}

fn material(cx: &Ctx, m: &Spanned<MaterialDoc>) -> Result<Material> {
    let span = m.span();
    let m = m.get_ref();
    let d = Material::default();
    let nonneg = |k: &str, v: Option<f64>, def: f32| -> Result<f32> {
        match v {
            None => Ok(def),
            Some(x) if x.is_finite() && x >= 0.0 => Ok(x as f32),
            Some(x) => Err(cx.err(
                span.clone(),
                format!("material.{k}: expected a number >= 0, found {x}"),
            )),
        }
    };
    let color = match m.color {
        None => d.color,
        Some(c) => {
            finite(cx, &span, "material.color", &c)?;
            if c.iter().any(|&x| x < 0.0) {
                return Err(cx.err(span, "material.color: components must not be negative"));
            }
            Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32)
        }
    };
    Ok(Material {
        color,
        ambient: nonneg("ambient", m.ambient, d.ambient)?,
        diffuse: nonneg("diffuse", m.diffuse, d.diffuse)?,
        specular: nonneg("specular", m.specular, d.specular)?,
        shininess: nonneg("shininess", m.shininess, d.shininess)?,
    })
}
