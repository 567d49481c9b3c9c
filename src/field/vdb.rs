//! OpenVDB level sets and fog volumes (`.vdb` files) as fields, kept sparse.
//!
//! The tree stays as the file has it: each 8³ leaf's values in one block, found through the
//! slot of its lower internal node (found by origin in a hash map, as the upper nodes and root
//! tiles are), and for every region without a leaf the value of the tile that covers it (a
//! 16³ or 32³ internal node's tile, a root tile, or the background). Inactive voxels and
//! tiles keep the values OpenVDB gives them, so the inside of a level set stays negative
//! without any dense grid: a 512³ level set costs its narrow band, not 512³ floats.
//!
//! Index space is OpenVDB's: voxel (i, j, k) of the tree sits where the grid's linear map puts
//! it, [`Tree::frame`] (a scale and translation, or any affine map: rotated, sheared, flipped).
//! The tree is never reordered, so a frame that is not axis-aligned with positive steps keeps
//! its matrix and rays go into index space through its inverse. The scene grid is the index
//! box of the active voxels and tiles grown by [`MARGIN`] voxels on each side; its node 0 is
//! index `offset`, and its frame is the tree's moved there.
//!
//! Invariants: `leaf_values` holds `LEAF_LEN` values per leaf in OpenVDB order (x slowest,
//! z fastest), `leaf_range[l]` the minimum and maximum of each of its 4³ octants;
//! `node4_values` / `node5_values` hold `N4_LEN` / `N5_LEN` tile values per internal node,
//! valid where the node has no child; `node4_leaf` holds `N4_LEN` slots per lower internal
//! node, the leaf in each or [`NO_LEAF`]; every value is finite.

mod read;

use std::path::Path;
use std::sync::Arc;

use glam::{IVec3, UVec3};
use rustc_hash::FxHashMap;

use super::{Frame, Grid};
use crate::error::{Error, Result};

/// Values in a leaf (8³), a lower internal node (16³ tiles) and an upper one (32³ tiles).
pub const LEAF_LEN: usize = 512;
pub const N4_LEN: usize = 4096;
pub const N5_LEN: usize = 32768;

/// Voxels of background around the active voxels in the scene grid, so that the surface
/// closes inside the grid and the central-difference normals see past it.
pub const MARGIN: i32 = 2;

/// A lower internal node's slot that holds a tile, not a leaf.
pub(crate) const NO_LEAF: u32 = u32::MAX;

/// What covers an 8³ region of index space: a leaf (its index), or a tile (its value).
#[derive(Clone, Copy)]
enum Region {
    Leaf(u32),
    Tile(f32),
}

/// What covers a 128³ block of index space: a lower internal node (its index), or a tile.
#[derive(Clone, Copy)]
enum Upper {
    Node4(u32),
    Tile(f32),
}

/// The slot of index `c` in its lower internal node (16³ slots of 8³, x slowest).
pub(crate) fn n4_slot(c: IVec3) -> usize {
    (((c.x & 127) >> 3) << 8 | ((c.y & 127) >> 3) << 4 | (c.z & 127) >> 3) as usize
}

/// The octant of the leaf's run of 4 values `r` (offsets `4r..4r + 4`, OpenVDB order, which
/// keeps z fastest, so a run is in one octant): bit 2 for x ≥ 4, bit 1 for y, bit 0 for z.
pub(crate) fn octant_of_run(r: usize) -> usize {
    (r >> 4 & 4) | (r >> 2 & 2) | (r & 1)
}

/// Finds the regions of a box with one hash lookup per 128³ block it meets, not one or more
/// per region: it keeps the last block's lower internal node (or tile).
struct Regions<'a> {
    tree: &'a Tree,
    /// The 128³ block looked up last; `IVec3::ONE`, not a multiple of 128, before the first.
    key: IVec3,
    upper: Upper,
}

impl Regions<'_> {
    /// What covers the 8³ region at `origin` (a multiple of 8).
    #[inline]
    fn at(&mut self, origin: IVec3) -> Region {
        let key = origin & IVec3::splat(!127);
        if key != self.key {
            self.key = key;
            self.upper = match self.tree.node4.get(&key) {
                Some(&n) => Upper::Node4(n),
                None => Upper::Tile(self.tree.upper_value(key)),
            };
        }
        match self.upper {
            Upper::Node4(n) => {
                let i = n as usize * N4_LEN + n4_slot(origin);
                match self.tree.node4_leaf[i] {
                    NO_LEAF => Region::Tile(self.tree.node4_values[i]),
                    l => Region::Leaf(l),
                }
            }
            Upper::Tile(v) => Region::Tile(v),
        }
    }
}

/// A float grid's tree in index space.
#[derive(Debug)]
pub struct Tree {
    pub name: String,
    /// The grid's `class` metadata: "level set", "fog volume" or "unknown".
    pub class: String,
    pub background: f32,
    /// Where index (0, 0, 0) is and how each index axis steps in the world.
    pub frame: Frame,
    leaf_values: Vec<f32>,
    leaf_range: Vec<[(f32, f32); 8]>,
    node4: FxHashMap<IVec3, u32>,
    node4_values: Vec<f32>,
    node4_leaf: Vec<u32>,
    node5: FxHashMap<IVec3, u32>,
    node5_values: Vec<f32>,
    root_tiles: FxHashMap<IVec3, f32>,
    active_min: IVec3,
    active_max: IVec3,
    pub active_voxels: u64,
}

impl Tree {
    /// Grows the active box by the cube of `size` voxels at `origin`.
    fn extend_active(&mut self, origin: IVec3, size: i32) {
        self.active_min = self.active_min.min(origin);
        self.active_max = self.active_max.max(origin + IVec3::splat(size - 1));
    }

    pub fn leaf_count(&self) -> usize {
        self.leaf_range.len()
    }

    /// Bytes the tree holds: node values, leaf ranges, the lower nodes' leaf slots and the
    /// hash maps' buckets (key, value and control byte each).
    pub fn memory_bytes(&self) -> usize {
        let buckets = self.node4.capacity() + self.node5.capacity() + self.root_tiles.capacity();
        (self.leaf_values.len()
            + self.node4_values.len()
            + self.node4_leaf.len()
            + self.node5_values.len())
            * 4
            + self.leaf_range.len() * 64
            + buckets * (12 + 4 + 1)
    }

    fn regions(&self) -> Regions<'_> {
        Regions {
            tree: self,
            key: IVec3::ONE,
            upper: Upper::Tile(0.0),
        }
    }

    /// The value at index `c`.
    #[inline]
    pub fn value(&self, c: IVec3) -> f32 {
        match self.regions().at(c & IVec3::splat(!7)) {
            Region::Leaf(l) => {
                let n = ((c.x & 7) << 6 | (c.y & 7) << 3 | (c.z & 7)) as usize;
                self.leaf_values[l as usize * LEAF_LEN + n]
            }
            Region::Tile(v) => v,
        }
    }

    /// The value of the 128³ block at `c` (a multiple of 128) where it has no lower internal
    /// node: an upper node's tile, a root tile or the background.
    fn upper_value(&self, c: IVec3) -> f32 {
        let root = c & IVec3::splat(!4095);
        if let Some(&n) = self.node5.get(&root) {
            let i =
                (((c.x & 4095) >> 7) << 10 | ((c.y & 4095) >> 7) << 5 | (c.z & 4095) >> 7) as usize;
            return self.node5_values[n as usize * N5_LEN + i];
        }
        self.root_tiles
            .get(&root)
            .copied()
            .unwrap_or(self.background)
    }

    /// The values at index `lo + (x, y, z)` for `x, y, z < side`, each coordinate clamped to
    /// `hi`, x fastest: what [`value`](Self::value) gives at each, with one lookup per 8³
    /// region the block meets (a leaf, or the tile that covers the region: tiles are at least
    /// that big) instead of one per node. The clamped coordinates and the runs are worked out
    /// once for the block, so that a node costs a load and a store. `side` is at most a
    /// cell's, `MAX_CELL + 1`.
    pub fn block(&self, lo: IVec3, hi: IVec3, side: usize, out: &mut [f32]) {
        debug_assert_eq!(out.len(), side * side * side);
        const MOST: usize = super::MAX_CELL as usize + 1;
        // Along each axis: each node's clamped coordinate within its 8³ region (`pos`), and
        // the runs of nodes that lie in one region (`runs`: first node, end, region origin).
        // (Kept small: these are set up for every block, and 65 nodes meet at most 9 regions.)
        const RUNS: usize = MOST.div_ceil(8) + 1;
        let mut pos = [[0u8; MOST]; 3];
        let mut runs = [[(0usize, 0usize, 0i32); RUNS]; 3];
        let mut n_runs = [0usize; 3];
        for a in 0..3 {
            for (d, p) in pos[a][..side].iter_mut().enumerate() {
                let c = (lo[a] + d as i32).min(hi[a]);
                *p = (c & 7) as u8;
                let (r, n) = (&mut runs[a], &mut n_runs[a]);
                if *n > 0 && r[*n - 1].2 == c & !7 {
                    r[*n - 1].1 = d + 1;
                } else {
                    r[*n] = (d, d + 1, c & !7);
                    *n += 1;
                }
            }
        }
        // One lookup per region the block meets (at most 2³ for a cell of up to 8 voxels),
        // then its part of the block row by row.
        let mut regions = self.regions();
        for &(z0, z1, rz) in &runs[2][..n_runs[2]] {
            for &(y0, y1, ry) in &runs[1][..n_runs[1]] {
                for &(x0, x1, rx) in &runs[0][..n_runs[0]] {
                    let region = regions.at(IVec3::new(rx, ry, rz));
                    for z in z0..z1 {
                        for y in y0..y1 {
                            let i = (z * side + y) * side;
                            let row = &mut out[i + x0..i + x1];
                            match region {
                                Region::Leaf(l) => {
                                    // A leaf holds its values x slowest, z fastest.
                                    let leaf =
                                        &self.leaf_values[l as usize * LEAF_LEN..][..LEAF_LEN];
                                    let yz = (pos[1][y] << 3 | pos[2][z]) as usize;
                                    for (o, &px) in row.iter_mut().zip(&pos[0][x0..x1]) {
                                        *o = leaf[(px as usize) << 6 | yz];
                                    }
                                }
                                Region::Tile(v) => row.fill(v),
                            }
                        }
                    }
                }
            }
        }
    }

    /// A minimum and maximum over the index box `lo..=hi`, from the 4³ octants of leaves and
    /// from tiles that it meets: a box that meets no leaf is settled by its tiles alone,
    /// without reading a voxel.
    pub fn range(&self, lo: IVec3, hi: IVec3) -> (f32, f32) {
        let (b0, b1) = (lo >> 3i32, (hi >> 3i32) + 1);
        let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
        let mut regions = self.regions();
        // Exclusive ranges: inclusive ones cost a check an iteration.
        for z in b0.z..b1.z {
            for y in b0.y..b1.y {
                for x in b0.x..b1.x {
                    let origin = IVec3::new(x, y, z) << 3i32;
                    match regions.at(origin) {
                        Region::Leaf(l) => {
                            // The octants the box meets, by their bit along each axis.
                            let o0 = ((lo - origin).max(IVec3::ZERO) >> 2i32).as_uvec3();
                            let o1 = ((hi - origin).min(IVec3::splat(7)) >> 2i32).as_uvec3() + 1;
                            let octants = &self.leaf_range[l as usize];
                            for ox in o0.x..o1.x {
                                for oy in o0.y..o1.y {
                                    for oz in o0.z..o1.z {
                                        let (a, b) = octants[(ox << 2 | oy << 1 | oz) as usize];
                                        min = min.min(a);
                                        max = max.max(b);
                                    }
                                }
                            }
                        }
                        Region::Tile(v) => {
                            min = min.min(v);
                            max = max.max(v);
                        }
                    }
                }
            }
        }
        (min, max)
    }
}

/// A `.vdb` field: one float grid's tree and where the scene grid sits in its index space.
#[derive(Clone, Debug)]
pub struct Vdb {
    pub tree: Arc<Tree>,
    /// Index coordinate of scene grid node 0.
    pub offset: IVec3,
    pub dims: UVec3,
    /// The scene grid's frame: the tree's, with node 0 at index `offset`.
    pub frame: Frame,
}

impl Vdb {
    /// Reads the grid named `grid` (OpenVDB's grid name), or the first float grid, from an
    /// OpenVDB file. The file may take at most `max_bytes`, and so may the decoded tree.
    pub fn read(path: &Path, grid: Option<&str>, max_bytes: u64) -> Result<Vdb> {
        let bad = |msg: String| Error::Usage(format!("{}: {msg}", path.display()));
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        if meta.is_dir() {
            return Err(bad("is a directory, expected a .vdb file".into()));
        }
        if meta.len() == 0 {
            return Err(bad("is empty, expected an OpenVDB file".into()));
        }
        if meta.len() > max_bytes {
            return Err(bad(format!(
                "has {} MiB, more than the memory budget of {} MiB",
                meta.len() >> 20,
                max_bytes >> 20
            )));
        }
        let data = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Vdb::from_bytes(&data, grid, max_bytes - meta.len()).map_err(bad)
    }

    /// Reads a grid from the bytes of an OpenVDB file, as [`Vdb::read`] does; the decoded tree
    /// may take at most `max_bytes`. The error says what is wrong, without a file name.
    pub fn from_bytes(
        data: &[u8],
        grid: Option<&str>,
        max_bytes: u64,
    ) -> std::result::Result<Vdb, String> {
        let (version, grids) = read::descriptors(data)?;
        let listing = || {
            grids
                .iter()
                .map(|g| format!("\"{}\" ({})", g.plain_name(), g.type_name))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let chosen = match grid {
            Some(name) => grids
                .iter()
                .find(|g| g.plain_name() == name || g.name == name)
                .ok_or_else(|| {
                    format!(
                        "has no grid named \"{name}\" (it has {})",
                        if grids.is_empty() {
                            "none".into()
                        } else {
                            listing()
                        }
                    )
                })?,
            None => grids.iter().find(|g| g.is_scalar()).ok_or_else(|| {
                if grids.is_empty() {
                    "holds no grids".to_string()
                } else {
                    format!("has no float grid (it has {})", listing())
                }
            })?,
        };
        let tree = read::grid(data, version, chosen, max_bytes)?;
        if tree.active_min.x > tree.active_max.x {
            return Err(format!(
                "grid \"{}\" has no active voxels: there is no surface to render",
                tree.name
            ));
        }
        let lo = tree.active_min.as_i64vec3() - MARGIN as i64;
        let span = tree.active_max.as_i64vec3() + MARGIN as i64 - lo + 1;
        if lo.min_element() < i32::MIN as i64 || (lo + span).max_element() > i32::MAX as i64 {
            return Err(format!(
                "the active voxels of grid \"{}\" reach the edge of OpenVDB's index space",
                tree.name
            ));
        }
        let max = super::MAX_DIM as i64;
        if span.max_element() > max {
            return Err(format!(
                "the active voxels of grid \"{}\" span {:?} voxels; the grid may have at most {max} nodes a side",
                tree.name,
                span.to_array()
            ));
        }
        let m = tree.frame.matrix();
        let origin = tree.frame.point_to_world(lo.as_dvec3());
        let frame = Frame::affine(origin, [m.x_axis, m.y_axis, m.z_axis]).ok_or_else(|| {
            format!(
                "the transform of grid \"{}\" puts its active voxels beyond finite coordinates",
                tree.name
            )
        })?;
        Ok(Vdb {
            frame,
            offset: lo.as_ivec3(),
            dims: span.as_uvec3(),
            tree: Arc::new(tree),
        })
    }

    /// The scene grid: the active box plus the margin, in the file's world coordinates.
    pub fn grid(&self) -> Grid {
        Grid {
            dims: self.dims,
            frame: self.frame,
            cell: 4,
        }
    }

    /// The raw value at scene grid node (i, j, k).
    #[inline]
    pub fn value(&self, i: u32, j: u32, k: u32) -> f32 {
        self.tree
            .value(self.offset + UVec3::new(i, j, k).as_ivec3())
    }

    /// The raw values of scene grid nodes `lo + (x, y, z)`, clamped to `hi`, for
    /// `x, y, z < side`, x fastest (see [`Tree::block`]).
    pub fn block(&self, lo: UVec3, hi: UVec3, side: usize, out: &mut [f32]) {
        let o = self.offset;
        self.tree
            .block(o + lo.as_ivec3(), o + hi.as_ivec3(), side, out);
    }

    /// The raw minimum and maximum over scene grid nodes `lo..=hi`.
    pub fn range(&self, lo: UVec3, hi: UVec3) -> (f32, f32) {
        self.tree
            .range(self.offset + lo.as_ivec3(), self.offset + hi.as_ivec3())
    }
}
