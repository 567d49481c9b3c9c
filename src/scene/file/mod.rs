//! The TOML scene format (SPEC 2): a document is read in three steps. Serde reads its shape
//! (`doc`: unknown keys and words are refused, and the error names the key it met them at);
//! `field` reads each field's source (primitives, volume files, meshes) and settles the grid;
//! this module checks the rest (positive sizes, finite numbers, CSG names, camera, lights,
//! material). Every error names the file, the line and the key.

mod doc;
mod field;

use std::ops::Range;
use std::path::Path;

use glam::{DVec3, UVec3, Vec3};
use serde_path_to_error::Segment;
use toml::Spanned;

use self::doc::{CameraDoc, Doc, GridDoc, MaterialDoc, SpacingDoc};
use self::field::{Parsed, PendingMesh, SceneGrid};
use super::{CameraSpec, Light, LoadLimits, Material, Scene};
use crate::csg::{Expr, MAX_STACK, Op};
use crate::error::{Error, Result};
use crate::field::{Frame, Grid, MAX_CELL, MAX_DIM};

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
    let doc = read_doc(&cx)?;
    let Some(fields_doc) = &doc.fields else {
        return Err(Error::scene(
            file,
            None,
            "no [fields] table: a scene needs at least one field",
        ));
    };
    let (fields_span, fields_doc) = (fields_doc.span(), fields_doc.get_ref());
    if fields_doc.is_empty() {
        return Err(cx.err(
            fields_span,
            "[fields] is empty: a scene needs at least one field",
        ));
    }
    if fields_doc.len() > Op::MAX_SLOTS {
        return Err(cx.err(fields_span, format!("more than {} fields", Op::MAX_SLOTS)));
    }

    // Fields in name order; the grid comes from [grid] or the file fields, which must agree.
    let mut grid = SceneGrid {
        grid: doc
            .grid
            .as_ref()
            .map(|g| grid_from_doc(&cx, g))
            .transpose()?,
        fixed: (doc.grid.as_ref()).is_some_and(|g| {
            let g = g.get_ref();
            g.origin.is_some() || g.spacing.is_some()
        }),
    };
    // Each file is read within what the fields before it left of the budget.
    let mut parsed = Vec::with_capacity(fields_doc.len());
    let mut left = *limits;
    for (name, fd) in fields_doc {
        let f = field::read(&cx, name, fd.span(), fd.get_ref(), dir, &left, &mut grid)?;
        left.max_memory = left.max_memory.saturating_sub(f.memory_bytes());
        parsed.push(f);
    }
    let grid = scene_grid(&cx, grid.grid, &parsed)?;
    let fields = field::finish(&cx, parsed, &grid, limits)?;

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

    Ok(Scene {
        name: file.to_string(),
        grid,
        fields,
        csg,
        camera: doc.camera.as_ref().map(|c| camera(&cx, c)).transpose()?,
        lights: lights(&cx, doc.light.as_deref().unwrap_or_default())?,
        material: match &doc.material {
            None => Material::default(),
            Some(m) => material(&cx, m)?,
        },
    })
}

/// The document's shape, or an error at the key where it goes wrong.
fn read_doc(cx: &Ctx) -> Result<Doc> {
    let at = |e: &toml::de::Error, key: String| {
        let msg = e.message().trim().replace('\n', " ");
        let msg = if key.is_empty() {
            msg
        } else {
            format!("{key}: {msg}")
        };
        match e.span() {
            Some(span) => cx.err(span, msg),
            None => Error::scene(cx.file, None, msg),
        }
    };
    let de = toml::Deserializer::parse(cx.text).map_err(|e| at(&e, String::new()))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        // The path as the scene spells it: table keys joined by dots (no array positions; the
        // line says which entry), without the segments of toml's span wrapper.
        let mut key = String::new();
        for seg in e.path().iter() {
            if let Segment::Map { key: k } = seg
                && !k.starts_with("$__serde_spanned")
            {
                if !key.is_empty() {
                    key.push('.');
                }
                key.push_str(k);
            }
        }
        at(e.inner(), key)
    })
}

/// The scene's grid once every field is read: the one from [grid] or a file, else one fitted
/// around the meshes.
fn scene_grid(cx: &Ctx, grid: Option<Grid>, parsed: &[Parsed]) -> Result<Grid> {
    let meshes: Vec<&PendingMesh> = parsed
        .iter()
        .filter_map(|p| match p {
            Parsed::Mesh(m) => Some(m),
            Parsed::Ready(_) => None,
        })
        .collect();
    match grid {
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
            Ok(g)
        }
        None if !meshes.is_empty() => field::fitted_grid(cx, &meshes),
        None => Err(Error::scene(
            cx.file,
            None,
            "no [grid] table, and no file or mesh field defines the grid",
        )),
    }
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

fn lights(cx: &Ctx, docs: &[Spanned<doc::LightDoc>]) -> Result<Vec<Light>> {
    let mut lights = Vec::with_capacity(docs.len());
    for l in docs {
        let span = l.span();
        let l = l.get_ref();
        finite(cx, &span, "light.position", &l.position)?;
        let color = l.color.unwrap_or([1.0; 3]);
        finite(cx, &span, "light.color", &color)?;
        if color.iter().any(|&c| c < 0.0) {
            return Err(cx.err(span, "light.color: components must not be negative"));
        }
        lights.push(Light {
            position: DVec3::from_array(l.position),
            color: DVec3::from_array(color).as_vec3(),
        });
    }
    Ok(lights)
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
