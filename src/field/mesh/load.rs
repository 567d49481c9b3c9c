//! Triangle meshes read from files: PLY (ASCII and binary), OFF, OBJ and STL, each optionally
//! gzipped (`.gz` after the format's own extension).
//!
//! Every loader ends in [`TriMesh::checked`], so whatever the format, a loaded mesh has finite
//! vertices, every index in range, no triangle of zero area (they are skipped; a mesh with
//! nothing left is refused), exactly equal positions welded into one vertex (STL stores each
//! corner apart; welding is what lets the signed distance see shared edges), and no vertex that
//! no triangle uses. Polygons are fan-triangulated. Counts declared in a header are checked
//! against the memory budget before anything is allocated from them.

use std::io::Read;
use std::path::Path;

use glam::DVec3;
use rustc_hash::FxHashMap;

use crate::error::{Error, Result};

/// An indexed triangle mesh in its file's own coordinates.
#[derive(Clone, Debug, Default)]
pub struct TriMesh {
    pub vertices: Vec<DVec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// Bytes one vertex and one triangle take while loading, for the budget checks.
const VERTEX_BYTES: u64 = 24;
const TRIANGLE_BYTES: u64 = 12;

impl TriMesh {
    /// Bytes its vertices and triangles hold.
    pub fn memory_bytes(&self) -> u64 {
        self.vertices.len() as u64 * VERTEX_BYTES + self.triangles.len() as u64 * TRIANGLE_BYTES
    }
}

/// The mesh formats, by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Format {
    Ply,
    Off,
    Obj,
    Stl,
}

impl TriMesh {
    /// Reads a mesh file; the format comes from the extension (`.ply`, `.off`, `.obj`, `.stl`,
    /// each optionally followed by `.gz`). `max_bytes` bounds the decompressed file and the mesh.
    pub fn read(path: &Path, max_bytes: u64) -> Result<TriMesh> {
        let bad = |msg: String| Error::Usage(format!("{}: {msg}", path.display()));
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        let (stem, gz) = match name.strip_suffix(".gz") {
            Some(s) => (s.to_string(), true),
            None => (name.clone(), false),
        };
        let format = match stem.rsplit_once('.').map(|(_, e)| e) {
            Some("ply") => Format::Ply,
            Some("off") => Format::Off,
            Some("obj") => Format::Obj,
            Some("stl") => Format::Stl,
            _ => {
                return Err(bad(
                    "unknown mesh format: expected .ply, .off, .obj or .stl (optionally .gz)"
                        .into(),
                ));
            }
        };
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        if meta.is_dir() {
            return Err(bad("is a directory, expected a mesh file".into()));
        }
        if meta.len() > max_bytes {
            return Err(bad(format!(
                "{} MiB is more than the memory budget of {} MiB",
                meta.len() >> 20,
                max_bytes >> 20
            )));
        }
        let raw = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let bytes = if gz {
            let mut out = Vec::new();
            flate2::read::MultiGzDecoder::new(&raw[..])
                .take(max_bytes.saturating_add(1))
                .read_to_end(&mut out)
                .map_err(|e| bad(format!("not a valid gzip file: {e}")))?;
            if out.len() as u64 > max_bytes {
                return Err(bad(format!(
                    "decompresses to more than the memory budget of {} MiB",
                    max_bytes >> 20
                )));
            }
            out
        } else {
            raw
        };
        if bytes.iter().all(u8::is_ascii_whitespace) {
            return Err(bad("is empty".into()));
        }
        let mesh = match format {
            Format::Ply => read_ply(&bytes, max_bytes),
            Format::Off => read_off(&bytes, max_bytes),
            Format::Obj => read_obj(&bytes),
            Format::Stl => read_stl(&bytes, max_bytes),
        }
        .map_err(bad)?;
        mesh.checked().map_err(bad)
    }

    /// Validates, welds and compacts the mesh (see the module comment).
    pub fn checked(self) -> std::result::Result<TriMesh, String> {
        let n = self.vertices.len();
        if let Some(at) = self.vertices.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "vertex {at} has a coordinate that is not a finite number"
            ));
        }
        if self.triangles.is_empty() {
            return Err("has no faces".into());
        }
        if let Some((t, &v)) = self
            .triangles
            .iter()
            .enumerate()
            .find_map(|(t, tri)| tri.iter().find(|&&v| v as usize >= n).map(|v| (t, v)))
        {
            return Err(format!(
                "triangle {t} refers to vertex {v}, but there are only {n} vertices"
            ));
        }
        // Weld by exact position (-0 and +0 are one point), numbering vertices in order of
        // first use so that unused ones drop out.
        let key = |p: DVec3| (p + DVec3::ZERO).to_array().map(f64::to_bits);
        let mut ids: FxHashMap<[u64; 3], u32> = FxHashMap::default();
        let mut remap = vec![u32::MAX; n];
        let mut vertices = Vec::new();
        let mut triangles = Vec::with_capacity(self.triangles.len());
        for tri in &self.triangles {
            let [a, b, c] = tri.map(|v| self.vertices[v as usize]);
            let cross = (b - a).cross(c - a).length();
            let longest = (b - a)
                .length_squared()
                .max((c - b).length_squared())
                .max((a - c).length_squared());
            // Zero area up to rounding (the vertices are finite, checked above): such a
            // triangle has no normal to give a sign.
            if cross <= 1e-12 * longest {
                continue;
            }
            let t = tri.map(|v| {
                let v = v as usize;
                if remap[v] == u32::MAX {
                    let id = *ids.entry(key(self.vertices[v])).or_insert_with(|| {
                        vertices.push(self.vertices[v]);
                        (vertices.len() - 1) as u32
                    });
                    remap[v] = id;
                }
                remap[v]
            });
            triangles.push(t);
        }
        if triangles.is_empty() {
            return Err(format!(
                "all {} triangles are degenerate (zero area)",
                self.triangles.len()
            ));
        }
        Ok(TriMesh {
            vertices,
            triangles,
        })
    }

    /// The smallest box around the vertices.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        self.vertices.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), &v| (lo.min(v), hi.max(v)),
        )
    }
}

/// Refuses declared counts whose mesh would not fit the budget.
fn budget(vertices: u64, faces: u64, max_bytes: u64) -> std::result::Result<(), String> {
    let need = vertices
        .saturating_mul(VERTEX_BYTES)
        .saturating_add(faces.saturating_mul(TRIANGLE_BYTES));
    if need > max_bytes {
        return Err(format!(
            "the header declares {vertices} vertices and {faces} faces, {} MiB, more than the memory budget of {} MiB",
            need >> 20,
            max_bytes >> 20
        ));
    }
    Ok(())
}

/// The next three words of `words` as a point (the text formats' `x y z`); `None` where one is
/// missing or not a number.
fn three_numbers<'a>(words: &mut impl Iterator<Item = &'a str>) -> Option<DVec3> {
    let mut v = [0.0; 3];
    for c in &mut v {
        *c = words.next()?.parse().ok()?;
    }
    Some(DVec3::from_array(v))
}

/// Appends the fan triangulation of a polygon.
fn fan(poly: &[u32], out: &mut Vec<[u32; 3]>) {
    for i in 1..poly.len().saturating_sub(1) {
        out.push([poly[0], poly[i], poly[i + 1]]);
    }
}

/// Converts a face's indices to `u32`, naming the face if one cannot be a vertex index.
fn face_indices(
    raw: impl IntoIterator<Item = i64>,
    face: usize,
    vertices: usize,
) -> std::result::Result<Vec<u32>, String> {
    let mut out = vec![];
    for v in raw {
        if v < 0 || v as u64 >= vertices as u64 {
            return Err(format!(
                "face {face} refers to vertex {v}, but there are only {vertices} vertices"
            ));
        }
        out.push(v as u32);
    }
    if out.len() < 3 {
        return Err(format!(
            "face {face} has {} vertices, a face needs at least 3",
            out.len()
        ));
    }
    Ok(out)
}

// ---- OFF ----

/// Object File Format: `OFF`, then `nv nf ne`, then nv lines `x y z`, then nf lines
/// `n i1 … in` (anything after a line's values, such as colours, is ignored; `#` starts a
/// comment).
fn read_off(bytes: &[u8], max_bytes: u64) -> std::result::Result<TriMesh, String> {
    let text = std::str::from_utf8(bytes).map_err(|_| "OFF: not a text file".to_string())?;
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(n, l)| (n + 1, l.split('#').next().unwrap_or("").trim()))
        .filter(|(_, l)| !l.is_empty());
    let (first_line, first) = lines.next().ok_or("OFF: is empty")?;
    let mut head: Vec<&str> = first.split_whitespace().collect();
    let magic = head.remove(0);
    if !magic.ends_with("OFF") || magic.len() > 4 {
        return Err(format!(
            "line {first_line}: expected the OFF header, found \"{magic}\""
        ));
    }
    if magic.len() == 4 && !["COFF", "NOFF"].contains(&magic) {
        return Err(format!(
            "line {first_line}: {magic} is not supported (OFF, COFF or NOFF)"
        ));
    }
    let (count_line, counts) = if head.is_empty() {
        let (n, l) = lines
            .next()
            .ok_or("OFF: ends before the vertex and face counts")?;
        (n, l.split_whitespace().collect::<Vec<_>>())
    } else {
        (first_line, head)
    };
    let count = |i: usize| -> std::result::Result<u64, String> {
        counts
            .get(i)
            .and_then(|s| s.parse::<u64>().ok())
            .ok_or_else(|| {
                format!("line {count_line}: expected the counts \"vertices faces edges\"")
            })
    };
    let (nv, nf) = (count(0)?, count(1)?);
    budget(nv, nf, max_bytes)?;
    // Each vertex line has at least 6 bytes ("0 0 0\n"), each face line 8: a header that
    // promises more than the file can hold is a truncated file, refused before allocating.
    if nv.saturating_mul(6).saturating_add(nf.saturating_mul(8)) > bytes.len() as u64 {
        return Err(format!(
            "the header declares {nv} vertices and {nf} faces, more than the {} bytes of the file can hold (truncated?)",
            bytes.len()
        ));
    }
    let mut vertices = Vec::with_capacity(nv as usize);
    for i in 0..nv {
        let (n, l) = lines
            .next()
            .ok_or_else(|| format!("ends after {i} of {nv} vertices (truncated?)"))?;
        let v = three_numbers(&mut l.split_whitespace())
            .ok_or_else(|| format!("line {n}: expected a vertex \"x y z\", found \"{l}\""))?;
        if !v.is_finite() {
            return Err(format!(
                "line {n}: vertex {i} has a coordinate that is not a finite number"
            ));
        }
        vertices.push(v);
    }
    let mut triangles = Vec::with_capacity(nf as usize);
    for f in 0..nf as usize {
        let (n, l) = lines
            .next()
            .ok_or_else(|| format!("ends after {f} of {nf} faces (truncated?)"))?;
        let mut it = l.split_whitespace().map(|s| s.parse::<i64>());
        let k = match it.next() {
            Some(Ok(k)) if k >= 0 => k as usize,
            _ => return Err(format!("line {n}: expected a face \"n i1 ... in\"")),
        };
        let raw: Vec<i64> = it
            .take(k)
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| format!("line {n}: face {f}: expected {k} whole-number indices"))?;
        if raw.len() < k {
            return Err(format!(
                "line {n}: face {f} declares {k} vertices but lists {}",
                raw.len()
            ));
        }
        let poly = face_indices(raw, f, vertices.len()).map_err(|e| format!("line {n}: {e}"))?;
        fan(&poly, &mut triangles);
    }
    Ok(TriMesh {
        vertices,
        triangles,
    })
}

// ---- PLY ----

/// A PLY vertex: only x, y and z are kept, in whatever numeric type the file has.
#[derive(Default)]
struct PlyVertex {
    p: [f64; 3],
}

/// A PLY face: the `vertex_indices` (or `vertex_index`) list.
#[derive(Default)]
struct PlyFace {
    indices: Vec<i64>,
}

fn scalar(p: &ply_rs_bw::ply::Property) -> Option<f64> {
    use ply_rs_bw::ply::Property as P;
    Some(match *p {
        P::Char(v) => v as f64,
        P::UChar(v) => v as f64,
        P::Short(v) => v as f64,
        P::UShort(v) => v as f64,
        P::Int(v) => v as f64,
        P::UInt(v) => v as f64,
        P::Float(v) => v as f64,
        P::Double(v) => v,
        _ => return None,
    })
}

impl ply_rs_bw::ply::PropertyAccess for PlyVertex {
    fn new() -> Self {
        PlyVertex::default()
    }

    fn set_property(
        &mut self,
        key: &str,
        property: ply_rs_bw::ply::Property,
    ) -> ply_rs_bw::ply::PropertyAccessResult {
        let axis = match key {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return ply_rs_bw::ply::PropertyAccessResult::Ignored,
        };
        // A list named x is refused by the header check; NaN marks anything else odd.
        self.p[axis] = scalar(&property).unwrap_or(f64::NAN);
        ply_rs_bw::ply::PropertyAccessResult::Set
    }
}

impl ply_rs_bw::ply::PropertyAccess for PlyFace {
    fn new() -> Self {
        PlyFace::default()
    }

    fn set_property(
        &mut self,
        key: &str,
        property: ply_rs_bw::ply::Property,
    ) -> ply_rs_bw::ply::PropertyAccessResult {
        use ply_rs_bw::ply::Property as P;
        if key != "vertex_indices" && key != "vertex_index" {
            return ply_rs_bw::ply::PropertyAccessResult::Ignored;
        }
        self.indices = match property {
            P::ListChar(v) => v.into_iter().map(i64::from).collect(),
            P::ListUChar(v) => v.into_iter().map(i64::from).collect(),
            P::ListShort(v) => v.into_iter().map(i64::from).collect(),
            P::ListUShort(v) => v.into_iter().map(i64::from).collect(),
            P::ListInt(v) => v.into_iter().map(i64::from).collect(),
            P::ListUInt(v) => v.into_iter().map(i64::from).collect(),
            // Float lists are refused by the header check.
            _ => vec![],
        };
        ply_rs_bw::ply::PropertyAccessResult::Set
    }
}

fn read_ply(bytes: &[u8], max_bytes: u64) -> std::result::Result<TriMesh, String> {
    use ply_rs_bw::parser::{Parser, Reader};
    use ply_rs_bw::ply::{DefaultElement, PropertyType, ScalarType};
    // The parser's messages can run over several lines; errors here are one line.
    let ply_err = |e: ply_rs_bw::parser::ParseError| {
        let text = e.to_string();
        let parts: Vec<&str> = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect();
        format!("PLY: {}", parts.join(": "))
    };
    if !bytes.starts_with(b"ply") {
        return Err("not a PLY file (it does not start with \"ply\")".into());
    }
    let mut reader = Reader::new(std::io::BufReader::new(bytes));
    let vp = Parser::<PlyVertex>::new();
    let fp = Parser::<PlyFace>::new();
    let other = Parser::<DefaultElement>::new();
    let header = vp.read_header(&mut reader).map_err(ply_err)?;
    let el = |name: &str| header.elements.iter().find(|(_, e)| e.name == name);
    let (_, vdef) = el("vertex").ok_or("PLY: the header has no vertex element")?;
    let (_, fdef) = el("face").ok_or("has no faces (the PLY header has no face element)")?;
    for axis in ["x", "y", "z"] {
        match vdef.properties.iter().find(|(k, _)| k.as_str() == axis) {
            Some((_, p)) if matches!(p.data_type, PropertyType::Scalar(_)) => {}
            Some(_) => return Err(format!("PLY: vertex property {axis} is a list")),
            None => return Err(format!("PLY: the vertex element has no {axis} property")),
        }
    }
    let list = fdef
        .properties
        .iter()
        .find(|(k, _)| k.as_str() == "vertex_indices" || k.as_str() == "vertex_index");
    match list.map(|(_, p)| &p.data_type) {
        Some(PropertyType::List(_, ScalarType::Float | ScalarType::Double)) => {
            return Err("PLY: the face indices are floating-point numbers".into());
        }
        Some(PropertyType::List(_, _)) => {}
        _ => {
            return Err(
                "PLY: the face element has no vertex_indices (or vertex_index) list".into(),
            );
        }
    }
    budget(vdef.count as u64, fdef.count as u64, max_bytes)?;
    let mut vertices = vec![];
    let mut faces = vec![];
    for (_, e) in &header.elements {
        match e.name.as_str() {
            "vertex" => {
                vertices = vp
                    .read_payload_for_element(&mut reader, e, &header)
                    .map_err(ply_err)?
            }
            "face" => {
                faces = fp
                    .read_payload_for_element(&mut reader, e, &header)
                    .map_err(ply_err)?
            }
            // Other elements (edges, materials) must still be read past.
            _ => {
                other
                    .read_payload_for_element(&mut reader, e, &header)
                    .map_err(ply_err)?;
            }
        }
    }
    let vertices: Vec<DVec3> = vertices
        .into_iter()
        .map(|v| DVec3::from_array(v.p))
        .collect();
    let mut triangles = Vec::with_capacity(faces.len());
    for (f, face) in faces.into_iter().enumerate() {
        fan(
            &face_indices(face.indices, f, vertices.len())?,
            &mut triangles,
        );
    }
    Ok(TriMesh {
        vertices,
        triangles,
    })
}

// ---- OBJ ----

fn read_obj(bytes: &[u8]) -> std::result::Result<TriMesh, String> {
    let options = tobj::LoadOptions {
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
        single_index: false,
    };
    // Materials do not shape the surface: they are not looked for.
    let (models, _) = tobj::load_obj_buf(&mut std::io::BufReader::new(bytes), &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| format!("OBJ: {e}"))?;
    let mut mesh = TriMesh::default();
    for m in models {
        let base = mesh.vertices.len();
        let n = m.mesh.positions.len() / 3;
        mesh.vertices.extend(
            m.mesh
                .positions
                .chunks_exact(3)
                .map(|c| DVec3::new(c[0], c[1], c[2])),
        );
        for (f, t) in m.mesh.indices.chunks_exact(3).enumerate() {
            let tri = face_indices(t.iter().map(|&i| i as i64), f, n)
                .map_err(|e| format!("object \"{}\": {e}", m.name))?;
            mesh.triangles.push([0, 1, 2].map(|k| tri[k] + base as u32));
        }
    }
    Ok(mesh)
}

// ---- STL ----

/// Binary STL: an 80-byte header, a little-endian `u32` triangle count, then 50 bytes per
/// triangle (normal, three vertices, attribute). ASCII STL: `solid`, then `facet normal …`,
/// `outer loop`, `vertex x y z` lines, `endloop`, `endfacet`, …, `endsolid`. A file whose length
/// is exactly what its binary count says is binary, even if its header starts with "solid"
/// (many exporters write that).
fn read_stl(bytes: &[u8], max_bytes: u64) -> std::result::Result<TriMesh, String> {
    let binary_len = |n: u64| 84 + 50 * n;
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
        if binary_len(n) == bytes.len() as u64 {
            budget(3 * n, n, max_bytes)?;
            let mut mesh = TriMesh {
                vertices: Vec::with_capacity(3 * n as usize),
                triangles: Vec::with_capacity(n as usize),
            };
            for rec in bytes[84..].chunks_exact(50) {
                let f = |o: usize| {
                    f32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]]) as f64
                };
                let base = mesh.vertices.len() as u32;
                for corner in 0..3 {
                    let o = 12 + 12 * corner;
                    mesh.vertices.push(DVec3::new(f(o), f(o + 4), f(o + 8)));
                }
                mesh.triangles.push([base, base + 1, base + 2]);
            }
            return Ok(mesh);
        }
        // A binary file whose header happens to start with "solid" is not text either.
        if !bytes.trim_ascii_start().starts_with(b"solid") || std::str::from_utf8(bytes).is_err() {
            return Err(format!(
                "binary STL: the header declares {n} triangles, {} bytes, but the file has {} (truncated?)",
                binary_len(n),
                bytes.len()
            ));
        }
    }
    if !bytes.trim_ascii_start().starts_with(b"solid") {
        return Err(
            "not an STL file: too short for binary STL and it does not start with \"solid\"".into(),
        );
    }
    let text = std::str::from_utf8(bytes).map_err(|_| "ASCII STL: not a text file")?;
    let mut mesh = TriMesh::default();
    let mut facet: Vec<u32> = vec![];
    let mut in_facet = false;
    let mut ended = false;
    for (n, line) in text.lines().enumerate().map(|(n, l)| (n + 1, l.trim())) {
        let mut it = line.split_whitespace();
        match it.next() {
            None | Some("solid") | Some("outer") | Some("endloop") => {}
            Some("facet") => {
                if in_facet {
                    return Err(format!("line {n}: facet inside a facet (missing endfacet)"));
                }
                in_facet = true;
                facet.clear();
            }
            Some("vertex") => {
                if !in_facet {
                    return Err(format!("line {n}: vertex outside a facet"));
                }
                let v = three_numbers(&mut it)
                    .ok_or_else(|| format!("line {n}: expected \"vertex x y z\""))?;
                if !v.is_finite() {
                    return Err(format!(
                        "line {n}: a vertex coordinate is not a finite number"
                    ));
                }
                mesh.vertices.push(v);
                facet.push(mesh.vertices.len() as u32 - 1);
            }
            Some("endfacet") => {
                if facet.len() < 3 {
                    return Err(format!(
                        "line {n}: a facet has {} vertices, it needs at least 3",
                        facet.len()
                    ));
                }
                fan(&facet, &mut mesh.triangles);
                in_facet = false;
            }
            Some("endsolid") => {
                ended = true;
                break;
            }
            Some(other) => return Err(format!("line {n}: unexpected \"{other}\" in ASCII STL")),
        }
        if (mesh.vertices.len() as u64).saturating_mul(VERTEX_BYTES) > max_bytes {
            return Err(format!(
                "line {n}: the mesh is larger than the memory budget of {} MiB",
                max_bytes >> 20
            ));
        }
    }
    if in_facet || !ended {
        return Err("ASCII STL: ends before endsolid (truncated?)".into());
    }
    Ok(mesh)
}
