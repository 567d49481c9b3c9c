//! The OpenVDB file format (file versions 222 to 224, as OpenVDB 3 to 12 write it), for
//! float and double grids with the standard 5-4-3 tree: archive header, grid descriptors,
//! per-grid metadata and transform (any of OpenVDB's linear maps), tree topology (root tiles,
//! internal node masks and tile values, leaf masks) and leaf buffers, with none, zlib or Blosc
//! (LZ4) compression, with or without active-mask compression and half-float storage.
//!
//! Invariants: the whole file is in memory and every read is bounds-checked, so corrupt or
//! truncated input is an error, never a panic; every allocation is either a fixed node size
//! or bounded by the bytes left in the file, and decoded nodes are counted against the memory
//! budget as they are made. Inactive values are restored as OpenVDB restores them (from the
//! background, its negation or the stored inactive values), which is what keeps the inside of
//! a level set negative.
//!
//! The leaf buffers (most of a file, and of its reading time) are found one after the other,
//! since each one's length is only known from its header, and then decompressed and decoded
//! on all cores, each into its own block of values. Whatever the thread count, the tree and
//! any error are those of a reading leaf by leaf: the error of the first bad leaf in file
//! order.

use glam::{DVec3, IVec3};
use rayon::prelude::*;
use rustc_hash::FxHashMap;

use super::{LEAF_LEN, N4_LEN, N5_LEN, NO_LEAF, Tree, n4_slot, octant_of_run};
use crate::field::Frame;
use crate::field::orient::{self, FileFrame};

const MAGIC: i64 = 0x5644_4220;
/// The first version with per-node metadata for mask compression; older files are refused.
const VERSION_NODE_MASK_COMPRESSION: u32 = 222;
const VERSION_MAX: u32 = 224;

const COMPRESS_ZIP: u32 = 0x1;
const COMPRESS_ACTIVE_MASK: u32 = 0x2;
const COMPRESS_BLOSC: u32 = 0x4;

/// What an error says, without the file name (the caller adds it).
pub type Msg = String;

/// A grid as listed in the file.
#[derive(Clone, Debug)]
pub struct Descriptor {
    pub name: String,
    pub type_name: String,
    instance_parent: String,
    grid_pos: u64,
    block_pos: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    F32,
    F64,
}

impl Descriptor {
    /// The scalar type of a float or double grid with the standard tree, and whether its
    /// buffers are stored as half floats; `None` for every other grid type.
    fn scalar(&self) -> Option<(Scalar, bool)> {
        let (base, half) = match self.type_name.strip_suffix("_HalfFloat") {
            Some(b) => (b, true),
            None => (self.type_name.as_str(), false),
        };
        match base {
            "Tree_float_5_4_3" => Some((Scalar::F32, half)),
            "Tree_double_5_4_3" => Some((Scalar::F64, half)),
            _ => None,
        }
    }

    pub fn is_scalar(&self) -> bool {
        self.scalar().is_some()
    }

    /// The grid's name without the suffix OpenVDB adds to tell apart grids of the same name.
    pub fn plain_name(&self) -> &str {
        self.name.split('\u{1e}').next().unwrap_or(&self.name)
    }
}

/// A cursor over the file's bytes; every read checks the length first.
struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Bytes<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], Msg> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len());
        match end {
            Some(end) => {
                let s = &self.data[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            None => Err(format!(
                "truncated: {what} needs {n} bytes at byte {}, the file has {}",
                self.pos,
                self.data.len()
            )),
        }
    }

    fn seek(&mut self, pos: u64, what: &str) -> Result<(), Msg> {
        if pos > self.data.len() as u64 {
            return Err(format!(
                "{what} is at byte {pos}, past the end of the file ({} bytes)",
                self.data.len()
            ));
        }
        self.pos = pos as usize;
        Ok(())
    }

    fn u8(&mut self, what: &str) -> Result<u8, Msg> {
        Ok(self.take(1, what)?[0])
    }

    fn u32(&mut self, what: &str) -> Result<u32, Msg> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn i32(&mut self, what: &str) -> Result<i32, Msg> {
        Ok(self.u32(what)? as i32)
    }

    fn i64(&mut self, what: &str) -> Result<i64, Msg> {
        let b = self.take(8, what)?;
        Ok(i64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    fn f64(&mut self, what: &str) -> Result<f64, Msg> {
        Ok(f64::from_bits(self.i64(what)? as u64))
    }

    fn dvec3(&mut self, what: &str) -> Result<DVec3, Msg> {
        Ok(DVec3::new(
            self.f64(what)?,
            self.f64(what)?,
            self.f64(what)?,
        ))
    }

    fn ivec3(&mut self, what: &str) -> Result<IVec3, Msg> {
        Ok(IVec3::new(
            self.i32(what)?,
            self.i32(what)?,
            self.i32(what)?,
        ))
    }

    /// A length-prefixed string; the length is checked against the bytes left.
    fn string(&mut self, what: &str) -> Result<String, Msg> {
        let n = self.u32(what)? as usize;
        Ok(String::from_utf8_lossy(self.take(n, what)?).into_owned())
    }

    /// One value of the grid's scalar type, as f32.
    fn scalar(&mut self, s: Scalar, what: &str) -> Result<f32, Msg> {
        Ok(match s {
            Scalar::F32 => f32::from_bits(self.u32(what)?),
            Scalar::F64 => self.f64(what)? as f32,
        })
    }

    /// A leaf's mask, without an allocation.
    fn leaf_mask(&mut self, what: &str) -> Result<[u64; LEAF_LEN / 64], Msg> {
        let b = self.take(LEAF_LEN / 8, what)?;
        Ok(std::array::from_fn(|w| {
            u64::from_le_bytes(b[8 * w..8 * w + 8].try_into().expect("8 bytes"))
        }))
    }

    /// A node mask of `words` 64-bit words.
    fn mask(&mut self, words: usize, what: &str) -> Result<Vec<u64>, Msg> {
        let b = self.take(words * 8, what)?;
        Ok(b.chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect())
    }
}

#[inline]
fn bit(mask: &[u64], i: usize) -> bool {
    mask[i >> 6] >> (i & 63) & 1 != 0
}

/// Reads the archive header and the grid descriptors.
pub fn descriptors(data: &[u8]) -> Result<(u32, Vec<Descriptor>), Msg> {
    let mut b = Bytes { data, pos: 0 };
    if data.len() < 8 || b.i64("the magic number")? != MAGIC {
        return Err("not an OpenVDB file (no VDB magic number at the start)".into());
    }
    let version = b.u32("the file version")?;
    if !(VERSION_NODE_MASK_COMPRESSION..=VERSION_MAX).contains(&version) {
        return Err(format!(
            "file format version {version} is not supported (versions {VERSION_NODE_MASK_COMPRESSION} to {VERSION_MAX}, OpenVDB 3 and later)"
        ));
    }
    b.take(8, "the library version")?;
    if b.u8("the grid offsets flag")? != 1 {
        return Err("the file has no grid offsets (streamed files are not supported)".into());
    }
    b.take(36, "the file's UUID")?;
    skip_metadata(&mut b)?;
    let count = b.u32("the grid count")?;
    let mut grids = vec![];
    for g in 0..count {
        let what = format!("grid descriptor {g}");
        let name = b.string(&what)?;
        let type_name = b.string(&what)?;
        let instance_parent = b.string(&what)?;
        let grid_pos = b.i64(&what)?;
        let block_pos = b.i64(&what)?;
        let end_pos = b.i64(&what)?;
        let pos = |v: i64| u64::try_from(v).map_err(|_| format!("{what}: negative offset {v}"));
        let (grid_pos, block_pos, end_pos) = (pos(grid_pos)?, pos(block_pos)?, pos(end_pos)?);
        if !(grid_pos <= block_pos && block_pos <= end_pos && grid_pos >= b.pos as u64) {
            return Err(format!(
                "{what}: offsets {grid_pos}, {block_pos}, {end_pos} are out of order"
            ));
        }
        b.seek(end_pos, &format!("the end of grid \"{name}\""))?;
        grids.push(Descriptor {
            name,
            type_name,
            instance_parent,
            grid_pos,
            block_pos,
        });
    }
    Ok((version, grids))
}

/// Skips a metadata table, keeping nothing.
fn skip_metadata(b: &mut Bytes) -> Result<(), Msg> {
    read_metadata(b, |_, _, _| {})
}

/// Walks a metadata table: `seen(name, type, value bytes)` for each entry.
fn read_metadata(b: &mut Bytes, mut seen: impl FnMut(&str, &str, &[u8])) -> Result<(), Msg> {
    let count = b.u32("the metadata count")?;
    for _ in 0..count {
        let name = b.string("a metadata name")?;
        let ty = b.string("a metadata type")?;
        let n = b.u32("a metadata size")? as usize;
        let value = b.take(n, &format!("metadata \"{name}\""))?;
        seen(&name, &ty, value);
    }
    Ok(())
}

/// Counts decoded bytes against the budget.
struct Budget {
    left: u64,
}

impl Budget {
    fn spend(&mut self, bytes: u64) -> Result<(), Msg> {
        if bytes > self.left {
            return Err(
                "the decoded tree needs more than the memory budget (see --max-memory)".into(),
            );
        }
        self.left -= bytes;
        Ok(())
    }
}

/// How the values of one grid are stored.
struct Codec {
    version: u32,
    compression: u32,
    scalar: Scalar,
    half: bool,
    background: f32,
}

impl Codec {
    /// Bytes per stored value.
    fn value_size(&self) -> usize {
        match (self.half, self.scalar) {
            (true, _) => 2,
            (false, Scalar::F32) => 4,
            (false, Scalar::F64) => 8,
        }
    }
}

/// Reads grid `gd` into a [`Tree`]; `budget` bounds the bytes of decoded nodes.
pub fn grid(data: &[u8], version: u32, gd: &Descriptor, budget: u64) -> Result<Tree, Msg> {
    let Some((scalar, half)) = gd.scalar() else {
        return Err(format!(
            "grid \"{}\" has type {}, not a float grid",
            gd.plain_name(),
            gd.type_name
        ));
    };
    if !gd.instance_parent.is_empty() {
        return Err(format!(
            "grid \"{}\" shares the tree of grid \"{}\"; instanced grids are not supported",
            gd.plain_name(),
            gd.instance_parent
        ));
    }
    let mut budget = Budget { left: budget };
    let mut b = Bytes { data, pos: 0 };
    b.seek(gd.grid_pos, "the grid")?;
    let compression = b.u32("the grid compression")?;
    if compression & !(COMPRESS_ZIP | COMPRESS_ACTIVE_MASK | COMPRESS_BLOSC) != 0 {
        return Err(format!("unknown compression flags {compression:#x}"));
    }
    let mut class = String::from("unknown");
    read_metadata(&mut b, |name, ty, value| {
        if name == "class" && ty == "string" {
            class = String::from_utf8_lossy(value).into_owned();
        }
    })?;
    let frame = transform(&mut b)?;

    let buffers = b.u32("the buffer count")?;
    if buffers != 1 {
        return Err(format!(
            "the tree has {buffers} buffers per node; only 1 is supported"
        ));
    }
    let background = b.scalar(scalar, "the background value")?;
    if !background.is_finite() {
        return Err(format!("the background value {background} is not finite"));
    }
    let codec = Codec {
        version,
        compression,
        scalar,
        half,
        background,
    };
    let mut tree = Tree {
        name: gd.plain_name().to_string(),
        class,
        background,
        frame,
        leaf_values: vec![],
        leaf_range: vec![],
        node4: FxHashMap::default(),
        node4_values: vec![],
        node4_leaf: vec![],
        node5: FxHashMap::default(),
        node5_values: vec![],
        root_tiles: FxHashMap::default(),
        active_min: IVec3::MAX,
        active_max: IVec3::MIN,
        active_voxels: 0,
    };
    let tiles = b.u32("the root tile count")?;
    let children = b.u32("the root child count")?;
    for _ in 0..tiles {
        let origin = b.ivec3("a root tile")?;
        let value = b.scalar(scalar, "a root tile")?;
        let active = b.u8("a root tile")? != 0;
        check_origin(origin, 4096, "a root tile")?;
        if !value.is_finite() {
            return Err(format!(
                "the root tile at {:?} has a value {value}",
                origin.to_array()
            ));
        }
        budget.spend(16)?;
        if tree.root_tiles.insert(origin, value).is_some() {
            return Err(format!("two root tiles at {:?}", origin.to_array()));
        }
        if active {
            tree.extend_active(origin, 4096);
        }
    }
    // Leaves in the order their buffers follow the topology.
    let mut leaf_order = vec![];
    for _ in 0..children {
        let origin = b.ivec3("a root child")?;
        check_origin(origin, 4096, "a root child")?;
        if tree.node5.contains_key(&origin) || tree.root_tiles.contains_key(&origin) {
            return Err(format!("two root entries at {:?}", origin.to_array()));
        }
        let children4 = internal(&mut b, &codec, &mut budget, &mut tree, origin, 5)?;
        for o4 in children4 {
            let leaves = internal(&mut b, &codec, &mut budget, &mut tree, o4, 4)?;
            for o3 in leaves {
                b.take(64, "a leaf mask")?;
                // Its values and its octants' ranges.
                budget.spend(LEAF_LEN as u64 * 4 + 64)?;
                leaf_order.push(o3);
            }
        }
    }

    b.seek(gd.block_pos, "the grid's leaf buffers")?;
    // Each leaf's bytes are found in file order (their lengths are only known by reading
    // their headers), then decoded on all cores. A leaf whose bytes cannot be found ends the
    // search; the leaves before it are still decoded first, so the error reported is the one
    // a leaf-by-leaf reading meets first.
    let mut stored = Vec::with_capacity(leaf_order.len());
    let mut unfound = None;
    for &origin in &leaf_order {
        let found = b.leaf_mask("a leaf mask").and_then(|mask| {
            Ok((
                origin,
                mask,
                locate(&mut b, &codec, &mask, LEAF_LEN, "a leaf")?,
            ))
        });
        match found {
            Ok(leaf) => stored.push(leaf),
            Err(e) => {
                unfound = Some(e);
                break;
            }
        }
    }
    tree.leaf_values = vec![0.0; stored.len() * LEAF_LEN];
    let mut decoded = vec![LeafSummary::default(); stored.len()];
    let first_error = tree
        .leaf_values
        .par_chunks_mut(LEAF_LEN)
        .zip(decoded.par_iter_mut())
        .zip(stored.par_iter())
        .enumerate()
        .filter_map(|(i, ((out, summary), (origin, mask, node)))| {
            decode_leaf(node, &codec, *origin, mask, out)
                .map(|s| *summary = s)
                .err()
                .map(|e| (i, e))
        })
        .min_by_key(|(i, _)| *i);
    if let Some((_, e)) = first_error {
        return Err(e);
    }
    if let Some(e) = unfound {
        return Err(e);
    }
    tree.node4_leaf = vec![NO_LEAF; tree.node4_values.len()];
    for ((origin, _, _), s) in stored.iter().zip(&decoded) {
        if s.active > 0 {
            tree.extend_active(*origin + s.active_min, 1);
            tree.extend_active(*origin + s.active_max, 1);
            tree.active_voxels += s.active;
        }
        // Every leaf was read as a child of a lower internal node, which is in the map.
        let n = tree.node4[&(*origin & IVec3::splat(!127))];
        tree.node4_leaf[n as usize * N4_LEN + n4_slot(*origin)] = tree.leaf_range.len() as u32;
        tree.leaf_range.push(s.range);
    }
    Ok(tree)
}

/// What the serial part of the reading keeps of a decoded leaf: its octants' ranges, and the box
/// (in the leaf's own coordinates) and number of its active voxels.
#[derive(Clone, Copy, Debug, Default)]
struct LeafSummary {
    /// The minimum and maximum of each octant.
    range: [(f32, f32); 8],
    active_min: IVec3,
    active_max: IVec3,
    active: u64,
}

/// Decodes one leaf's values into `out` (checked finite) and sums it up.
fn decode_leaf(
    node: &StoredNode,
    codec: &Codec,
    origin: IVec3,
    mask: &[u64],
    out: &mut [f32],
) -> Result<LeafSummary, Msg> {
    decode(node, codec, mask, out, "a leaf")?;
    if let Some(v) = out.iter().find(|v| !v.is_finite()) {
        return Err(format!(
            "the leaf at {:?} holds {v}, not a finite number",
            origin.to_array()
        ));
    }
    // Four lanes of minima and maxima an octant, folded at the end, so that a run of 4 is
    // one vector compare each way (the values are finite: no NaN to order).
    let mut lo = [[f32::INFINITY; 4]; 8];
    let mut hi = [[f32::NEG_INFINITY; 4]; 8];
    for (r, run) in out.chunks_exact(4).enumerate() {
        let o = octant_of_run(r);
        for k in 0..4 {
            let v = run[k];
            lo[o][k] = if v < lo[o][k] { v } else { lo[o][k] };
            hi[o][k] = if v > hi[o][k] { v } else { hi[o][k] };
        }
    }
    let range: [(f32, f32); 8] = std::array::from_fn(|o| {
        let fold = |l: [f32; 4], f: fn(f32, f32) -> f32| l.into_iter().reduce(f).unwrap_or(0.0);
        (fold(lo[o], f32::min), fold(hi[o], f32::max))
    });
    let (active_min, active_max) = active_box(mask);
    Ok(LeafSummary {
        range,
        active_min,
        active_max,
        active: mask.iter().map(|w| w.count_ones() as u64).sum(),
    })
}

/// The box of a leaf's set mask bits (voxel `x << 6 | y << 3 | z`, so word `x`, byte `y`, bit
/// `z`), read off the words without visiting each bit; `(IVec3::MAX, IVec3::MIN)` for none.
fn active_box(mask: &[u64]) -> (IVec3, IVec3) {
    let (Some(x0), Some(x1)) = (
        mask.iter().position(|&w| w != 0),
        mask.iter().rposition(|&w| w != 0),
    ) else {
        return (IVec3::MAX, IVec3::MIN);
    };
    let any = mask.iter().fold(0u64, |a, &w| a | w);
    // Bit y: some voxel of row y is set; bit z: some voxel of column z is.
    let ys = (0..8).fold(0u8, |a, y| a | u8::from(any >> (8 * y) & 0xff != 0) << y);
    let zs = (0..8).fold(0u8, |a, y| a | (any >> (8 * y)) as u8);
    let first = |b: u8| b.trailing_zeros() as i32;
    let last = |b: u8| 7 - b.leading_zeros() as i32;
    (
        IVec3::new(x0 as i32, first(ys), first(zs)),
        IVec3::new(x1 as i32, last(ys), last(zs)),
    )
}

/// The map from index to world space, from any of OpenVDB's linear maps: the scale and
/// translation maps (a negative scale flips its axis, as OpenVDB writes a flipped affine map
/// once simplified), and the affine and unitary maps, whatever they rotate, shear, flip or
/// permute. The frustum map is not linear (its voxels taper) and is refused, as is a name
/// OpenVDB does not register, a non-finite number and a map that spans no volume.
fn transform(b: &mut Bytes) -> Result<Frame, Msg> {
    let ty = b.string("the transform type")?;
    // A scale map stores its scale, then four vectors derived from it (voxel size, inverse,
    // inverse square, inverse twice), which are skipped.
    let scale = |b: &mut Bytes| -> Result<DVec3, Msg> {
        let s = b.dvec3("the transform")?;
        b.take(4 * 24, "the transform")?;
        Ok(s)
    };
    let frame = match ty.as_str() {
        "UniformScaleMap" | "ScaleMap" => FileFrame::aligned(DVec3::ZERO, scale(b)?),
        "UniformScaleTranslateMap" | "ScaleTranslateMap" => {
            let t = b.dvec3("the transform")?;
            FileFrame::aligned(t, scale(b)?)
        }
        "TranslationMap" => FileFrame::aligned(b.dvec3("the transform")?, DVec3::ONE),
        // OpenVDB writes a unitary map as the affine map it holds.
        "AffineMap" | "UnitaryMap" => affine_map(b, &ty)?,
        "NonlinearFrustumMap" => {
            return Err(
                "the grid's transform is a NonlinearFrustumMap, which is not linear \
                        (its voxels taper); only linear maps (scale, translation, affine, \
                        unitary) are supported"
                    .into(),
            );
        }
        other => {
            return Err(format!(
                "the grid's transform is of unknown type \"{other}\"; only OpenVDB's linear \
                 maps (scale, translation, affine, unitary) are supported"
            ));
        }
    };
    if !(frame.origin.is_finite() && frame.axes.iter().all(|a| a.is_finite())) {
        return Err(format!(
            "the grid's transform ({ty}) holds a non-finite number"
        ));
    }
    orient::affine(&frame).map_err(|m| format!("the grid's transform ({ty}): {m}"))
}

/// An affine map's 4×4 matrix as OpenVDB writes it (`Mat4d::write`: 16 doubles, row by row).
/// OpenVDB multiplies row vectors, `world = (i, j, k, 1) · M`, so row `a < 3` is the world
/// step of index axis `a` and row 3 the translation: the transpose of the column-vector
/// matrix. The last column must be (0, 0, 0, 1), or the map would be projective.
fn affine_map(b: &mut Bytes, ty: &str) -> Result<FileFrame, Msg> {
    let mut m = [[0.0; 4]; 4];
    for row in &mut m {
        for v in row.iter_mut() {
            *v = b.f64("the transform's matrix")?;
        }
    }
    let last = m.map(|row| row[3]);
    if last.iter().all(|v| v.is_finite()) && last != [0.0, 0.0, 0.0, 1.0] {
        return Err(format!(
            "the grid's transform ({ty}) is not affine: its matrix's last column is {last:?}, \
             expected [0.0, 0.0, 0.0, 1.0]"
        ));
    }
    let row = |r: usize| DVec3::new(m[r][0], m[r][1], m[r][2]);
    Ok(FileFrame {
        origin: row(3),
        axes: [row(0), row(1), row(2)],
    })
}

fn check_origin(o: IVec3, size: i32, what: &str) -> Result<(), Msg> {
    if (o & IVec3::splat(size - 1)) != IVec3::ZERO {
        return Err(format!(
            "{what} at {:?} is not on the {size}-voxel lattice",
            o.to_array()
        ));
    }
    Ok(())
}

/// Local coordinate of offset `n` in a node of `2^log2` voxels a side (x slowest, as OpenVDB).
#[inline]
fn local(n: usize, log2: u32) -> IVec3 {
    let m = (1usize << log2) - 1;
    IVec3::new(
        (n >> (2 * log2)) as i32,
        ((n >> log2) & m) as i32,
        (n & m) as i32,
    )
}

/// Reads the topology of one internal node (`level` 5: 32³ children of 128³ voxels, level 4:
/// 16³ children of 8³ voxels), keeps its tile values, and returns its children's origins in
/// file order; the caller reads the children, which follow in that order.
fn internal(
    b: &mut Bytes,
    codec: &Codec,
    budget: &mut Budget,
    tree: &mut Tree,
    origin: IVec3,
    level: u32,
) -> Result<Vec<IVec3>, Msg> {
    let (log2, child_size, len, what) = match level {
        5 => (5, 128, N5_LEN, "an internal node (32³)"),
        _ => (4, 8, N4_LEN, "an internal node (16³)"),
    };
    let child_mask = b.mask(len / 64, what)?;
    let value_mask = b.mask(len / 64, what)?;
    // Its tile values, and a lower node's leaf slots.
    budget.spend(len as u64 * if level == 4 { 8 } else { 4 } + 32)?;
    let table = if level == 5 {
        &mut tree.node5_values
    } else {
        &mut tree.node4_values
    };
    let start = table.len();
    table.resize(start + len, 0.0);
    values(b, codec, &value_mask, &mut table[start..], what)?;
    let index = (start / len) as u32;
    let mut children = vec![];
    for n in 0..len {
        let at = origin + local(n, log2) * child_size;
        if bit(&child_mask, n) {
            children.push(at);
            continue;
        }
        let v = if level == 5 {
            tree.node5_values[start + n]
        } else {
            tree.node4_values[start + n]
        };
        if !v.is_finite() {
            return Err(format!(
                "{what} at {:?} has a tile value {v}",
                origin.to_array()
            ));
        }
        if bit(&value_mask, n) {
            tree.extend_active(at, child_size);
        }
    }
    if level == 5 {
        tree.node5.insert(origin, index);
    } else {
        tree.node4.insert(origin, index);
    }
    Ok(children)
}

/// OpenVDB's per-node metadata byte: which inactive values a node has and how they are saved
/// (1, not named here, is "all inactive values are −background", the default case below).
const NO_MASK_OR_INACTIVE_VALS: u8 = 0;
const NO_MASK_AND_ONE_INACTIVE_VAL: u8 = 2;
const MASK_AND_NO_INACTIVE_VALS: u8 = 3;
const MASK_AND_ONE_INACTIVE_VAL: u8 = 4;
const MASK_AND_TWO_INACTIVE_VALS: u8 = 5;
const NO_MASK_AND_ALL_VALS: u8 = 6;

/// Reads a node's values into `out` (one per voxel or tile), restoring the inactive ones that
/// mask compression left out.
fn values(
    b: &mut Bytes,
    codec: &Codec,
    value_mask: &[u64],
    out: &mut [f32],
    what: &str,
) -> Result<(), Msg> {
    let node = locate(b, codec, value_mask, out.len(), what)?;
    decode(&node, codec, value_mask, out, what)
}

/// A node's values as the file stores them, found without decoding them: the inactive values
/// and the selection mask that mask compression keeps, and the stored values' bytes.
struct StoredNode<'a> {
    inactive: [f32; 2],
    /// Which inactive values are `inactive[1]` (the others are `inactive[0]`).
    selection: Option<Vec<u64>>,
    /// How many values are stored: one per node slot, or one per active one.
    count: usize,
    bytes: Stored<'a>,
}

/// The stored values' bytes, and how they are compressed.
enum Stored<'a> {
    Plain(&'a [u8]),
    Zip(&'a [u8]),
    Blosc(&'a [u8]),
}

/// Reads the header of the values of a node of `len` slots and finds their bytes, checking
/// everything that needs no decompression; `b` is left after them.
fn locate<'a>(
    b: &mut Bytes<'a>,
    codec: &Codec,
    value_mask: &[u64],
    len: usize,
    what: &str,
) -> Result<StoredNode<'a>, Msg> {
    let meta = if codec.version >= VERSION_NODE_MASK_COMPRESSION {
        b.u8(what)?
    } else {
        NO_MASK_AND_ALL_VALS
    };
    if meta > NO_MASK_AND_ALL_VALS {
        return Err(format!("{what} has an unknown value layout {meta}"));
    }
    let bg = codec.background;
    let mut inactive1 = bg;
    let mut inactive0 = if meta == NO_MASK_OR_INACTIVE_VALS {
        bg
    } else {
        -bg
    };
    if matches!(
        meta,
        NO_MASK_AND_ONE_INACTIVE_VAL | MASK_AND_ONE_INACTIVE_VAL | MASK_AND_TWO_INACTIVE_VALS
    ) {
        inactive0 = b.scalar(codec.scalar, what)?;
        if meta == MASK_AND_TWO_INACTIVE_VALS {
            inactive1 = b.scalar(codec.scalar, what)?;
        }
    }
    let selection = if matches!(
        meta,
        MASK_AND_NO_INACTIVE_VALS | MASK_AND_ONE_INACTIVE_VAL | MASK_AND_TWO_INACTIVE_VALS
    ) {
        Some(b.mask(len / 64, what)?)
    } else {
        None
    };
    let active: usize = value_mask.iter().map(|w| w.count_ones() as usize).sum();
    let sparse = codec.compression & COMPRESS_ACTIVE_MASK != 0 && meta != NO_MASK_AND_ALL_VALS;
    let count = if sparse { active } else { len };
    let bytes = count * codec.value_size();
    let stored = if codec.compression & (COMPRESS_BLOSC | COMPRESS_ZIP) != 0 {
        let n = b.i64(what)?;
        if n <= 0 {
            let stored = n.unsigned_abs();
            if stored != bytes as u64 {
                return Err(format!(
                    "{what} stores {stored} uncompressed bytes, expected {bytes}"
                ));
            }
            Stored::Plain(b.take(bytes, what)?)
        } else {
            let packed = b.take(usize::try_from(n).unwrap_or(usize::MAX), what)?;
            if codec.compression & COMPRESS_BLOSC != 0 {
                Stored::Blosc(packed)
            } else {
                Stored::Zip(packed)
            }
        }
    } else {
        Stored::Plain(b.take(bytes, what)?)
    };
    Ok(StoredNode {
        inactive: [inactive0, inactive1],
        selection,
        count,
        bytes: stored,
    })
}

/// Decodes a node found by [`locate`] into `out`, restoring the inactive values.
fn decode(
    node: &StoredNode,
    codec: &Codec,
    value_mask: &[u64],
    out: &mut [f32],
    what: &str,
) -> Result<(), Msg> {
    let bytes = node.count * codec.value_size();
    let raw: std::borrow::Cow<[u8]> = match node.bytes {
        Stored::Plain(s) => s.into(),
        Stored::Blosc(p) => blosc(p, bytes).map_err(|e| format!("{what}: {e}"))?.into(),
        Stored::Zip(p) => unzip(p, bytes).map_err(|e| format!("{what}: {e}"))?.into(),
    };
    if node.count == out.len() {
        to_f32(&raw, codec, out);
        return Ok(());
    }
    // The active values, on the stack for a leaf; then the inactive ones around them.
    let mut leaf = [0.0; LEAF_LEN];
    let mut big = vec![];
    let stored = if node.count <= LEAF_LEN {
        &mut leaf[..node.count]
    } else {
        big.resize(node.count, 0.0);
        &mut big[..]
    };
    to_f32(&raw, codec, stored);
    let [inactive0, inactive1] = node.inactive;
    out.fill(inactive0);
    if let Some(selection) = &node.selection {
        for i in set_bits(selection) {
            out[i] = inactive1;
        }
    }
    // `count` is the number of active bits, so each active slot gets one stored value.
    for (i, &v) in set_bits(value_mask).zip(stored.iter()) {
        out[i] = v;
    }
    Ok(())
}

/// The indices of the set bits of a mask, in order.
fn set_bits(words: &[u64]) -> impl Iterator<Item = usize> + '_ {
    words.iter().enumerate().flat_map(|(w, &word)| {
        std::iter::successors((word != 0).then_some(word), |&m| {
            let m = m & (m - 1);
            (m != 0).then_some(m)
        })
        .map(move |m| w * 64 + m.trailing_zeros() as usize)
    })
}

/// Stored values (little-endian, of the grid's type) as f32, one per slot of `out`.
fn to_f32(raw: &[u8], codec: &Codec, out: &mut [f32]) {
    match (codec.half, codec.scalar) {
        (true, _) => {
            for (o, c) in out.iter_mut().zip(raw.chunks_exact(2)) {
                *o = half::f16::from_le_bytes([c[0], c[1]]).to_f32();
            }
        }
        (false, Scalar::F32) => {
            for (o, c) in out.iter_mut().zip(raw.chunks_exact(4)) {
                *o = f32::from_le_bytes(c.try_into().expect("4 bytes"));
            }
        }
        (false, Scalar::F64) => {
            for (o, c) in out.iter_mut().zip(raw.chunks_exact(8)) {
                *o = f64::from_le_bytes(c.try_into().expect("8 bytes")) as f32;
            }
        }
    }
}

fn unzip(packed: &[u8], bytes: usize) -> Result<Vec<u8>, Msg> {
    use std::io::Read;
    let mut out = Vec::with_capacity(bytes);
    flate2::read::ZlibDecoder::new(packed)
        .take(bytes as u64 + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("corrupt zlib data ({e})"))?;
    if out.len() != bytes {
        return Err(format!(
            "zlib data holds {} bytes, expected {bytes}",
            out.len()
        ));
    }
    Ok(out)
}

/// Undoes Blosc's byte shuffle of a block: `src` holds byte `i` of every item, for each `i`
/// in turn, then the bytes past the last whole item as they were; `out` gets the items back.
fn unshuffle(src: &[u8], out: &mut [u8], typesize: usize) {
    let n = src.len() / typesize;
    let whole = n * typesize;
    if typesize == 4 {
        // Floats, nearly all the data: one pass over the four byte planes at once.
        let (p0, rest) = src.split_at(n);
        let (p1, rest) = rest.split_at(n);
        let (p2, p3) = rest.split_at(n);
        let planes = p0.iter().zip(p1).zip(p2).zip(&p3[..n]);
        for (w, (((&a, &b), &c), &d)) in out[..whole].chunks_exact_mut(4).zip(planes) {
            w.copy_from_slice(&[a, b, c, d]);
        }
    } else {
        for (i, plane) in src[..whole]
            .chunks_exact(n.max(1))
            .enumerate()
            .take(typesize)
        {
            for (w, &b) in out[..whole].chunks_exact_mut(typesize).zip(plane) {
                w[i] = b;
            }
        }
    }
    out[whole..].copy_from_slice(&src[whole..]);
}

/// Decodes a Blosc 1 buffer (the format c-blosc 1.x writes): a 16-byte header, then either
/// the bytes as they are or blocks, each split into streams compressed with LZ4 or zlib and
/// byte-shuffled by the type size. OpenVDB writes LZ4 with byte shuffle.
fn blosc(src: &[u8], bytes: usize) -> Result<Vec<u8>, Msg> {
    const SHUFFLE: u8 = 0x1;
    const MEMCPYED: u8 = 0x2;
    const BITSHUFFLE: u8 = 0x4;
    const DONT_SPLIT: u8 = 0x10;
    let bad = |m: &str| Err(format!("corrupt Blosc data ({m})"));
    if src.len() < 16 {
        return bad("shorter than its header");
    }
    let le = |at: usize| u32::from_le_bytes(src[at..at + 4].try_into().expect("4 bytes")) as usize;
    let (flags, typesize) = (src[2], src[3] as usize);
    let (nbytes, blocksize, cbytes) = (le(4), le(8), le(12));
    if nbytes != bytes {
        return Err(format!("Blosc data holds {nbytes} bytes, expected {bytes}"));
    }
    if cbytes > src.len() {
        return bad("its size is past the end of the data");
    }
    let src = &src[..cbytes];
    if flags & MEMCPYED != 0 {
        return match src.get(16..16 + nbytes) {
            Some(s) => Ok(s.to_vec()),
            None => bad("stored bytes are missing"),
        };
    }
    if flags & BITSHUFFLE != 0 {
        return Err("Blosc bit-shuffled data is not supported".into());
    }
    let codec = flags >> 5;
    if codec != 1 && codec != 3 {
        return Err(format!(
            "Blosc codec {codec} is not supported (LZ4 and zlib are)"
        ));
    }
    if blocksize == 0 || typesize == 0 {
        return bad("zero block or type size");
    }
    let nblocks = nbytes.div_ceil(blocksize);
    if src.len() < 16 + 4 * nblocks {
        return bad("block offsets are missing");
    }
    let shuffle = flags & SHUFFLE != 0 && typesize > 1;
    let mut out = vec![0u8; nbytes];
    let mut tmp = vec![0u8; if shuffle { blocksize.min(nbytes) } else { 0 }];
    for blk in 0..nblocks {
        let start = blk * blocksize;
        let bsize = blocksize.min(nbytes - start);
        let leftover = bsize < blocksize;
        let nsplits = if flags & DONT_SPLIT == 0 && !leftover {
            typesize
        } else {
            1
        };
        let neblock = bsize / nsplits;
        if neblock * nsplits != bsize {
            return bad("a block does not split evenly");
        }
        let mut at = le(16 + 4 * blk);
        let dest = if shuffle {
            &mut tmp[..bsize]
        } else {
            &mut out[start..start + bsize]
        };
        for s in 0..nsplits {
            let Some(cb) = src.get(at..at + 4) else {
                return bad("a stream header is past the end");
            };
            let cb = u32::from_le_bytes(cb.try_into().expect("4 bytes")) as usize;
            at += 4;
            let Some(stream) = src.get(at..at.saturating_add(cb)) else {
                return bad("a stream is past the end");
            };
            at += cb;
            let d = &mut dest[s * neblock..(s + 1) * neblock];
            if cb == neblock {
                d.copy_from_slice(stream);
            } else if codec == 1 {
                match lz4_flex::block::decompress_into(stream, d) {
                    Ok(n) if n == neblock => {}
                    _ => return bad("an LZ4 stream does not decode"),
                }
            } else {
                let v = unzip(stream, neblock)?;
                d.copy_from_slice(&v);
            }
        }
        if shuffle {
            unshuffle(&tmp[..bsize], &mut out[start..start + bsize], typesize);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A leaf's active box and count from its mask words are those of its set bits one by
    /// one: on empty, full, single-bit and random masks.
    #[test]
    fn the_active_box_is_that_of_the_set_bits() {
        let mut rng = crate::test_rng::Rng::new(0xac7);
        let mut masks = vec![[0u64; 8], [u64::MAX; 8]];
        masks.extend((0..512).step_by(37).map(|n| {
            let mut m = [0u64; 8];
            m[n / 64] = 1 << (n % 64);
            m
        }));
        for k in 0..200 {
            // Sparser as k grows: a few bits in a few words.
            masks.push(std::array::from_fn(|_| {
                (0..k % 4).fold(rng.u64(), |a, _| a & rng.u64())
                    & if rng.below(3) == 0 { 0 } else { !0 }
            }));
        }
        for m in masks {
            let (mut lo, mut hi) = (IVec3::MAX, IVec3::MIN);
            for c in set_bits(&m).map(|n| local(n, 3)) {
                (lo, hi) = (lo.min(c), hi.max(c));
            }
            assert_eq!(active_box(&m), (lo, hi), "mask {m:x?}");
        }
    }

    /// The unshuffle puts byte `i` of item `j` back from `i n + j`, as the format defines,
    /// for floats and other item sizes, with and without bytes past the last whole item.
    #[test]
    fn unshuffle_is_the_byte_transpose() {
        for typesize in 1..=9 {
            for len in [0, 1, 3, 4, 17, 64, 255, 1024] {
                let src: Vec<u8> = (0..len).map(|k| (k * 37 + typesize) as u8).collect();
                let n = len / typesize;
                let mut want = vec![0u8; len];
                for j in 0..n {
                    for i in 0..typesize {
                        want[j * typesize + i] = src[i * n + j];
                    }
                }
                want[n * typesize..].copy_from_slice(&src[n * typesize..]);
                let mut got = vec![0u8; len];
                unshuffle(&src, &mut got, typesize);
                assert_eq!(got, want, "type size {typesize}, {len} bytes");
            }
        }
    }
}
