//! The hierarchy's invariants, checked from the root down.

use glam::Vec3;

use super::Bvh;
use super::build::MAX_DEPTH;
use crate::accel::{EMPTY_BOX, check_leaf_run};
use crate::cells::CellGrid;

impl Bvh {
    /// Checks every invariant of the module doc against `cells`; says which one fails.
    pub fn validate(&self, cells: &CellGrid) -> Result<(), String> {
        if self.bounds.len() != self.nodes.len() {
            return Err(format!(
                "{} boxes for {} nodes",
                self.bounds.len(),
                self.nodes.len()
            ));
        }
        let mut seen = vec![false; cells.len()];
        let mut reached = vec![false; self.nodes.len()];
        let mut depth = 0;
        let box_of = self.check(cells, 0, 0, &mut seen, &mut reached, &mut depth)?;
        if self.bounds.first() != Some(&box_of) {
            return Err("the root's box is not its cells' box".into());
        }
        if let Some(c) = seen.iter().position(|s| !s) {
            return Err(format!("cell {c} is in no leaf"));
        }
        if let Some(i) = reached.iter().position(|r| !r) {
            return Err(format!("node {i} is not reached from the root"));
        }
        if depth != self.depth || depth > MAX_DEPTH {
            return Err(format!(
                "the nodes go {depth} deep, the hierarchy says {} (at most {MAX_DEPTH})",
                self.depth
            ));
        }
        Ok(())
    }

    /// Checks node `index` at depth `d` and below; returns the box of its cells.
    fn check(
        &self,
        cells: &CellGrid,
        index: usize,
        d: u32,
        seen: &mut [bool],
        reached: &mut [bool],
        depth: &mut u32,
    ) -> Result<[Vec3; 2], String> {
        if d > MAX_DEPTH {
            return Err(format!("node {index} is deeper than {MAX_DEPTH}"));
        }
        let node = *self
            .nodes
            .get(index)
            .ok_or(format!("node {index} is past the array"))?;
        if std::mem::replace(&mut reached[index], true) {
            return Err(format!("node {index} is reached twice"));
        }
        *depth = (*depth).max(d);
        let mut b = [Vec3::INFINITY, Vec3::NEG_INFINITY];
        if node.is_leaf() {
            let o = node.leaf_offset();
            let n = *self
                .leaves
                .get(o)
                .ok_or(format!("leaf {index}'s run is past the runs"))?
                as usize;
            let run = self
                .leaves
                .get(o + 1..o + 1 + n)
                .ok_or(format!("leaf {index}'s run is past the runs"))?;
            if n > self.leaf_cells as usize {
                return Err(format!(
                    "leaf {index} holds {n} cells, more than {}",
                    self.leaf_cells
                ));
            }
            check_leaf_run(cells, index, run, seen, None)?;
            for &c in run {
                b = [
                    b[0].min(cells.lo[c as usize]),
                    b[1].max(cells.hi[c as usize]),
                ];
            }
        } else {
            let c = node.first_child();
            if c <= index {
                return Err(format!("node {index}'s children {c} come before it"));
            }
            for k in [c, c + 1] {
                let [lo, hi] = self.check(cells, k, d + 1, seen, reached, depth)?;
                if lo == EMPTY_BOX[0] {
                    return Err(format!("node {k} holds no cells"));
                }
                b = [b[0].min(lo), b[1].max(hi)];
                if self.bounds[k] != [lo, hi] {
                    return Err(format!(
                        "node {k}'s box is {:?}, its cells' box is {:?}",
                        self.bounds[k],
                        [lo, hi]
                    ));
                }
            }
        }
        Ok(if b[0].x > b[1].x { EMPTY_BOX } else { b })
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::super::BvhNode;
    use super::super::build::MAX_DEPTH;
    use super::*;
    use crate::scene::{LoadLimits, Scene};

    fn cells_of(toml: &str) -> CellGrid {
        let scene = Scene::parse(toml, "test.toml", Path::new("."), &LoadLimits::default());
        CellGrid::build(&scene.expect("test scenes parse"))
    }

    fn sphere() -> CellGrid {
        let scene = Scene::load("sphere", &LoadLimits::default());
        CellGrid::build(&scene.expect("built-in scenes load"))
    }

    #[test]
    fn built_trees_validate_at_every_leaf_size() {
        let cells = sphere();
        assert!(cells.len() > 100);
        for leaf in [1, 2, 3, 4, 8, 64, 1 << 20] {
            let bvh = Bvh::build(&cells, leaf).expect("builds");
            bvh.validate(&cells)
                .unwrap_or_else(|e| panic!("leaf {leaf}: {e}"));
            let most = bvh
                .nodes
                .iter()
                .filter(|n| n.is_leaf())
                .map(|&n| bvh.leaf_run(n).len())
                .max();
            assert!(most.is_some_and(|m| m as u32 <= leaf), "leaf {leaf}");
            assert!(bvh.depth <= MAX_DEPTH);
        }
    }

    #[test]
    fn validate_refuses_a_corrupted_tree() {
        let cells = sphere();
        let fresh = || Bvh::build(&cells, 4).expect("builds");

        let mut t = fresh();
        let leaf = t.nodes.iter().rposition(|n| n.is_leaf()).expect("a leaf");
        t.bounds[leaf][1].y -= 0.5;
        assert!(t.validate(&cells).is_err(), "a leaf box short of its cells");

        let mut t = fresh();
        t.bounds[1][0].x -= 1.0;
        assert!(t.validate(&cells).is_err(), "a box wider than its cells");

        let mut t = fresh();
        let last = t.leaves.len() - 1;
        let other = t.leaves[1];
        t.leaves[last] = other;
        assert!(t.validate(&cells).is_err(), "a cell twice, one missing");

        let mut t = fresh();
        let first = t.nodes.iter().position(|n| n.is_leaf()).expect("a leaf");
        let o = t.nodes[first].leaf_offset();
        t.leaves[o] -= 1;
        assert!(t.validate(&cells).is_err(), "a cell missing");

        let mut t = fresh();
        t.leaf_cells = 1;
        assert!(t.validate(&cells).is_err(), "a leaf over the maximum");

        let mut t = fresh();
        t.nodes[0] = BvhNode::inner(0);
        assert!(t.validate(&cells).is_err(), "a node its own child");

        let mut t = fresh();
        t.depth += 1;
        assert!(t.validate(&cells).is_err(), "a depth not the nodes'");
    }

    /// Two blobs far apart: the root's cut falls between them, each child holding one.
    #[test]
    fn sah_separates_two_clusters() {
        let cells = cells_of(
            r#"
            csg = "a | b"
            [grid]
            dims = [97, 33, 33]
            [fields]
            a = { sphere = { center = [10, 16, 16], radius = 6 } }
            b = { sphere = { center = [86, 16, 16], radius = 6 } }
            "#,
        );
        let bvh = Bvh::build(&cells, 4).expect("builds");
        bvh.validate(&cells).expect("valid");
        let c = bvh.nodes[0].first_child();
        let [l, r] = [bvh.bounds[c], bvh.bounds[c + 1]];
        assert!(
            l[1].x < 48.0 && r[0].x > 48.0 || r[1].x < 48.0 && l[0].x > 48.0,
            "the root splits the blobs apart: {l:?} {r:?}"
        );
    }

    #[test]
    fn no_cells_make_an_empty_root() {
        let cells = cells_of(
            r#"
            [grid]
            dims = [17, 17, 17]
            [fields]
            a = { sphere = { center = [100, 100, 100], radius = 1 } }
            "#,
        );
        assert_eq!(cells.len(), 0);
        let bvh = Bvh::build(&cells, 4).expect("builds");
        bvh.validate(&cells).expect("valid");
        assert_eq!(bvh.nodes.len(), 1);
        assert!(bvh.nodes[0].is_leaf() && bvh.leaf_run(bvh.nodes[0]).is_empty());
        assert_eq!(bvh.bounds[0], EMPTY_BOX);
    }

    #[test]
    fn a_leaf_size_of_zero_is_refused() {
        assert!(Bvh::build(&sphere(), 0).is_err());
    }
}
