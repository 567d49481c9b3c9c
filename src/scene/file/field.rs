//! A scene's fields, read from their documents: primitives, volume files (raw, INR, NRRD,
//! NIfTI, MetaImage, DICOM, OpenVDB) and meshes. A file field brings its own grid, which must
//! agree with `[grid]` and with every other file field; a mesh waits until the grid is known
//! (it may be fitted around the meshes) and is then sampled on it. Each check is made once,
//! here, against the key that carries the value.

use std::ops::Range;
use std::path::{Path, PathBuf};

use glam::DVec3;

use super::doc::{Endian, FieldDoc, Inside, LAYOUT_KEYS, PrimitiveDoc, SOURCE_KEYS, SourceDoc};
use super::{Ctx, dims, finite, positive, spacing, unit};
use crate::error::{Error, Result};
use crate::field::mesh::{self, MeshField, MeshSdf, TriMesh};
use crate::field::volume::RawLayout;
use crate::field::{
    Field, Grid, MAX_DIM, Primitive, Source, Vdb, Volume, dicom, metaimage, nifti, nrrd,
};
use crate::scene::LoadLimits;

/// One field's document, with what every error about it needs.
struct At<'a> {
    cx: &'a Ctx<'a>,
    name: &'a str,
    span: Range<usize>,
    fd: &'a FieldDoc,
}

impl At<'_> {
    fn key(&self, k: &str) -> String {
        format!("fields.{}.{k}", self.name)
    }

    fn err(&self, msg: impl Into<String>) -> Error {
        self.cx.err(self.span.clone(), msg)
    }

    /// The point `v` at key `k`, which must be finite.
    fn point(&self, k: &str, v: [f64; 3]) -> Result<DVec3> {
        finite(self.cx, &self.span, &self.key(k), &v)?;
        Ok(DVec3::from_array(v))
    }

    fn positive(&self, k: &str, v: f64) -> Result<f64> {
        positive(self.cx, &self.span, &self.key(k), v)
    }

    fn unit(&self, k: &str, v: [f64; 3]) -> Result<DVec3> {
        unit(self.cx, &self.span, &self.key(k), v)
    }

    /// Refuses the first of the layout keys `names` the field sets, saying `why`.
    fn refuse(&self, names: &[&'static str], why: &str) -> Result<()> {
        match self.fd.layout_key(names) {
            Some(k) => Err(self.err(format!("{}: {why}", self.key(k)))),
            None => Ok(()),
        }
    }

    /// An error from reading the file that `source_key` names.
    fn read_err(&self, source_key: &str, e: Error) -> Error {
        match e {
            Error::Io { path, source } => self.err(format!(
                "{}: {}: {source}",
                self.key(source_key),
                path.display()
            )),
            other => self.err(format!("{}: {other}", self.key(source_key))),
        }
    }
}

/// The scene's grid as the fields are read: from `[grid]`, or from the first file field.
pub struct SceneGrid {
    pub grid: Option<Grid>,
    /// Whether its origin and spacing are fixed (stated in `[grid]`, or taken from a file), so
    /// that a file with another frame contradicts it.
    pub fixed: bool,
}

impl SceneGrid {
    /// Takes a file field's grid: the first one defines the grid (keeping `[grid]`'s cell
    /// size); a later one must agree.
    fn take(&mut self, at: &At, file: Grid) -> Result<()> {
        match &self.grid {
            Some(g) if g.dims != file.dims => Err(at.err(format!(
                "fields.{}: the file has dims {:?}, the scene grid {:?}; they must agree",
                at.name,
                file.dims.to_array(),
                g.dims.to_array()
            ))),
            // A file keeps its own geometry (SPEC 2); [grid] may restate it, or leave origin
            // and spacing out, but not contradict it.
            Some(g) if g.frame != file.frame && self.fixed => Err(at.err(format!(
                "fields.{}: the file's origin {:?} and spacing {:?} differ from the scene grid's {:?} and {:?}",
                at.name,
                file.frame.origin.to_array(),
                file.frame.spacing.to_array(),
                g.frame.origin.to_array(),
                g.frame.spacing.to_array()
            ))),
            Some(g) => {
                self.grid = Some(Grid { cell: g.cell, ..file });
                self.fixed = true;
                Ok(())
            }
            None => {
                self.grid = Some(file);
                self.fixed = true;
                Ok(())
            }
        }
    }
}

/// A field as read from the scene: ready, or a mesh waiting for the grid.
pub enum Parsed {
    Ready(Field),
    Mesh(PendingMesh),
}

impl Parsed {
    /// Bytes it holds: the field's data, or the mesh waiting for its grid.
    pub fn memory_bytes(&self) -> u64 {
        match self {
            Parsed::Ready(f) => f.source.memory_bytes(),
            Parsed::Mesh(m) => m.mesh.memory_bytes(),
        }
    }
}

pub struct PendingMesh {
    pub name: String,
    path: PathBuf,
    pub span: Range<usize>,
    mesh: TriMesh,
    /// As the scene gave it: only a fitted grid uses it.
    pub resolution: Option<u32>,
    band: f64,
    iso: f64,
    inside_above: bool,
}

/// Reads the field `name`; a file field's grid goes into `grid`.
pub fn read(
    cx: &Ctx,
    name: &str,
    span: Range<usize>,
    fd: &FieldDoc,
    dir: &Path,
    limits: &LoadLimits,
    grid: &mut SceneGrid,
) -> Result<Parsed> {
    let at = At { cx, name, span, fd };
    let source = fd.source().map_err(|found| {
        at.err(format!(
            "fields.{name}: needs exactly one of {SOURCE_KEYS}; found {found}"
        ))
    })?;
    let iso = fd.iso.unwrap_or(0.0);
    finite(cx, &at.span, &at.key("iso"), &[iso])?;
    let inside_above = fd.inside == Some(Inside::Above);
    let source = match source {
        SourceDoc::Primitive(p) => {
            at.refuse(&LAYOUT_KEYS, "only file or mesh fields take this key")?;
            Source::Primitive(primitive(&at, p)?)
        }
        SourceDoc::File(path) => {
            at.refuse(&["resolution", "band"], "only mesh fields take this key")?;
            let (source, file_grid) = read_file(&at, &dir.join(path), limits)?;
            grid.take(&at, file_grid)?;
            source
        }
        SourceDoc::Mesh(path) => {
            let mut m = read_mesh(&at, &dir.join(path), limits)?;
            (m.iso, m.inside_above) = (iso, inside_above);
            return Ok(Parsed::Mesh(m));
        }
    };
    Ok(Parsed::Ready(Field {
        name: name.to_string(),
        source,
        iso,
        inside_above,
    }))
}

fn primitive(at: &At, p: PrimitiveDoc) -> Result<Primitive> {
    Ok(match p {
        PrimitiveDoc::Sphere(s) => Primitive::Sphere {
            center: at.point("sphere.center", s.center)?,
            radius: at.positive("sphere.radius", s.radius)?,
        },
        PrimitiveDoc::Box(b) => {
            let (min, max) = (at.point("box.min", b.min)?, at.point("box.max", b.max)?);
            if min.cmpge(max).any() {
                let msg = format!("{}: min must be below max on every axis", at.key("box"));
                return Err(at.err(msg));
            }
            Primitive::Box { min, max }
        }
        PrimitiveDoc::Cylinder(c) => Primitive::Cylinder {
            center: at.point("cylinder.center", c.center)?,
            axis: at.unit("cylinder.axis", c.axis)?,
            radius: at.positive("cylinder.radius", c.radius)?,
            height: c
                .height
                .map(|h| at.positive("cylinder.height", h))
                .transpose()?,
        },
        PrimitiveDoc::Plane(p) => Primitive::Plane {
            point: at.point("plane.point", p.point)?,
            normal: at.unit("plane.normal", p.normal)?,
        },
        PrimitiveDoc::Torus(t) => Primitive::Torus {
            center: at.point("torus.center", t.center)?,
            axis: at.unit("torus.axis", t.axis)?,
            major: at.positive("torus.major", t.major)?,
            minor: at.positive("torus.minor", t.minor)?,
        },
    })
}

fn read_mesh(at: &At, path: &Path, limits: &LoadLimits) -> Result<PendingMesh> {
    let fd = at.fd;
    at.refuse(
        &[
            "dims", "type", "endian", "offset", "spacing", "grid", "series",
        ],
        "a mesh field takes only resolution and band besides iso and inside",
    )?;
    let resolution = match fd.resolution {
        None => None,
        Some(r) if (2..=MAX_DIM as i64).contains(&r) => Some(r as u32),
        Some(r) => {
            let k = at.key("resolution");
            return Err(at.err(format!("{k}: expected 2 to {MAX_DIM} nodes, found {r}")));
        }
    };
    let band = fd.band.unwrap_or(mesh::DEFAULT_BAND);
    if !(band.is_finite() && (mesh::MIN_BAND..=64.0).contains(&band)) {
        return Err(at.err(format!(
            "{}: expected {} to 64 voxels, found {band}",
            at.key("band"),
            mesh::MIN_BAND
        )));
    }
    let mesh = TriMesh::read(path, limits.max_memory).map_err(|e| at.read_err("mesh", e))?;
    Ok(PendingMesh {
        name: at.name.to_string(),
        path: path.to_path_buf(),
        span: at.span.clone(),
        mesh,
        resolution,
        band,
        iso: 0.0,
        inside_above: false,
    })
}

/// The grid fitted around every mesh of a scene that has no other grid: the union of their
/// boxes, the finest resolution and the widest band any of them asks for.
pub fn fitted_grid(cx: &Ctx, meshes: &[&PendingMesh]) -> Result<Grid> {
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

/// The fields in order, each mesh sampled on `grid`.
pub fn finish(
    cx: &Ctx,
    parsed: Vec<Parsed>,
    grid: &Grid,
    limits: &LoadLimits,
) -> Result<Vec<Field>> {
    // Every field's data and every mesh still to build count against the budget; a mesh's
    // distance field is built in what is left, and its triangles are let go after it.
    let mut held: u64 = parsed.iter().map(Parsed::memory_bytes).sum();
    let mut fields = Vec::with_capacity(parsed.len());
    for p in parsed {
        fields.push(match p {
            Parsed::Ready(f) => f,
            Parsed::Mesh(m) => {
                let left = limits.max_memory.saturating_sub(held);
                let sdf = MeshSdf::build(&m.mesh, grid, m.band, left).map_err(|e| {
                    cx.err(
                        m.span.clone(),
                        format!("fields.{}.mesh: {}: {e}", m.name, m.path.display()),
                    )
                })?;
                held = held + sdf.memory_bytes() as u64 - m.mesh.memory_bytes();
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
    Ok(fields)
}

/// A volume file and the grid it defines: an OpenVDB level set, a file with a header of its
/// own (INR, NRRD, NIfTI, MetaImage), a DICOM series (a directory, or a multi-frame file), or
/// raw samples laid out as the field's keys say.
fn read_file(at: &At, path: &Path, limits: &LoadLimits) -> Result<(Source, Grid)> {
    let (cx, span, fd) = (at.cx, &at.span, at.fd);
    let raw_keys = ["dims", "type", "endian", "offset", "spacing"];
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .map(str::to_ascii_lowercase);
    // A compressed NIfTI file goes by its inner extension.
    let ext = match &name {
        Some(n) if n.ends_with(".nii.gz") => Some("nii".to_string()),
        Some(n) if n.ends_with(".hdr.gz") => Some("hdr".to_string()),
        _ => path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase),
    };
    if ext.as_deref() == Some("vdb") {
        let why = "a .vdb file carries its own layout and transform; remove this key";
        at.refuse(&raw_keys, why)?;
        let vdb = Vdb::read(path, fd.grid.as_deref(), limits.max_memory)
            .map_err(|e| at.read_err("file", e))?;
        let grid = vdb.grid();
        return Ok((Source::Vdb(vdb), grid));
    }
    at.refuse(&["grid"], "only .vdb files hold named grids")?;
    let reader: Option<fn(&Path, u64) -> Result<Volume>> = match ext.as_deref() {
        Some("inr") => Some(Volume::read_inr),
        Some("nrrd" | "nhdr") => Some(nrrd::read_nrrd),
        Some("nii" | "hdr") => Some(nifti::read_nifti),
        Some("mha" | "mhd") => Some(metaimage::read_metaimage),
        _ => None,
    };
    // A directory, a .dcm file, or a file that says it is DICOM; not when the field lays the
    // file out as raw samples (a directory is then refused as one, and a raw file's first bytes
    // could be anything).
    let dicom = reader.is_none() && fd.layout_key(&raw_keys).is_none() && dicom::is_dicom(path);
    if !dicom {
        at.refuse(
            &["series"],
            "only DICOM series (a directory or a .dcm file) take this key",
        )?;
    }
    let vol = if dicom {
        dicom::read_dicom(path, fd.series.as_deref(), limits.max_memory)
            .map_err(|e| at.read_err("file", e))?
    } else if let (Some(read), Some(ext)) = (reader, &ext) {
        at.refuse(
            &raw_keys,
            &format!("a .{ext} file carries its own layout; remove this key"),
        )?;
        read(path, limits.max_memory).map_err(|e| at.read_err("file", e))?
    } else {
        let (Some(d), Some(sample)) = (fd.dims, fd.sample_type) else {
            return Err(at.err(format!(
                "fields.{}: a raw file needs dims and type (u8, u16, i16, f32) in the field (.inr, .nrrd, .nhdr, .nii, .hdr, .mha, .mhd and DICOM files carry their own)",
                at.name
            )));
        };
        let offset = fd.offset.unwrap_or(0);
        if offset < 0 {
            return Err(at.err(format!("{}: must not be negative", at.key("offset"))));
        }
        let layout = RawLayout {
            dims: dims(cx, span, &at.key("dims"), d)?,
            sample,
            big_endian: fd.endian == Some(Endian::Big),
            offset: offset as u64,
            spacing: spacing(cx, span, &at.key("spacing"), fd.spacing)?,
        };
        Volume::read_raw(path, &layout, limits.max_memory).map_err(|e| at.read_err("file", e))?
    };
    let grid = Grid {
        dims: vol.dims,
        frame: vol.frame,
        cell: 4,
    };
    Ok((Source::Volume(Box::new(vol)), grid))
}
