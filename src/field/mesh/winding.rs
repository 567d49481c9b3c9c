//! The generalised winding number of a triangle mesh (Jacobson et al. 2013), evaluated fast
//! with a bounding volume hierarchy (Barill et al. 2018, "Fast Winding Numbers for Soups and
//! Clouds").
//!
//! w(q) = Σ Ω_t(q) / 4π over the triangles, Ω_t the signed solid angle; it is 1 inside a
//! closed outward-oriented mesh, 0 outside, and degrades gracefully where the mesh has holes,
//! which is why it decides the sign where the mesh itself cannot. A node of the hierarchy
//! whose triangles are all far from q (distance > `BETA` × its radius) counts as one dipole:
//! its area-weighted normal sum at its area-weighted centroid. Nearby nodes are opened down
//! to their triangles, whose solid angles are exact (van Oosterom and Strackee 1983). Only the
//! first-order (dipole) term of Barill et al.'s expansion is kept: the result is a few per cent
//! off, and it is only ever compared with 0.5.
//!
//! Invariants: `tris` holds the triangles in hierarchy order; node `i` covers
//! `tris[start..start + count]`, and an inner node's children are `left` and `left + 1`.

use glam::DVec3;

/// Far-field threshold, in node radii: Barill et al.'s accuracy parameter.
const BETA: f64 = 2.0;
/// Triangles per leaf.
const LEAF: usize = 8;

#[derive(Clone, Debug)]
struct Node {
    /// Area-weighted centroid of the node's triangles.
    centre: DVec3,
    /// Distance from `centre` to the farthest vertex of the node's triangles.
    radius: f64,
    /// Σ area × unit normal = ½ Σ (b − a) × (c − a).
    normal: DVec3,
    /// Leaf: first triangle; inner: index of the left child (the right one follows it).
    left: u32,
    /// Triangles of a leaf; 0 for an inner node.
    count: u32,
}

#[derive(Clone, Debug)]
pub struct WindingTree {
    nodes: Vec<Node>,
    tris: Vec<[DVec3; 3]>,
}

/// Per-triangle sums the hierarchy is built from, computed once.
struct Prim {
    centroid: DVec3,
    /// ½ (b − a) × (c − a): area times unit normal.
    normal: DVec3,
    area: f64,
}

impl WindingTree {
    pub fn new(tris: Vec<[DVec3; 3]>) -> WindingTree {
        let prims: Vec<Prim> = tris
            .iter()
            .map(|t| {
                let normal = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]);
                Prim {
                    centroid: (t[0] + t[1] + t[2]) / 3.0,
                    normal,
                    area: normal.length(),
                }
            })
            .collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF + 1);
        nodes.push(Node {
            centre: DVec3::ZERO,
            radius: 0.0,
            normal: DVec3::ZERO,
            left: 0,
            count: 0,
        });
        build(&mut nodes, 0, 0, &mut order, &prims, &tris);
        WindingTree {
            nodes,
            tris: order.iter().map(|&i| tris[i as usize]).collect(),
        }
    }

    /// The winding number at `q`: about 1 inside, 0 outside.
    pub fn winding_number(&self, q: DVec3) -> f64 {
        let mut sum = 0.0;
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            let r = node.centre - q;
            let d = r.length();
            if d > BETA * node.radius {
                // Far field: one dipole.
                sum += node.normal.dot(r) / (d * d * d);
            } else if node.count > 0 {
                // Near leaf: exact solid angles.
                let s = node.left as usize;
                for t in &self.tris[s..s + node.count as usize] {
                    sum += solid_angle(t, q);
                }
            } else {
                stack[top] = node.left;
                stack[top + 1] = node.left + 1;
                top += 2;
            }
        }
        sum / (4.0 * std::f64::consts::PI)
    }
}

/// The signed solid angle of triangle `t` seen from `q`: positive when q is on the side its
/// normal `(b − a) × (c − a)` points away from.
pub fn solid_angle(t: &[DVec3; 3], q: DVec3) -> f64 {
    let a = t[0] - q;
    let b = t[1] - q;
    let c = t[2] - q;
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let det = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    2.0 * det.atan2(den)
}

/// Fills node `at` for the triangles `order` (which start at `start` in the final order),
/// splitting at the median of the longest axis of their centroids; `order` is permuted in
/// place so that every node's triangles end up contiguous.
fn build(
    nodes: &mut Vec<Node>,
    at: usize,
    start: usize,
    order: &mut [u32],
    prims: &[Prim],
    tris: &[[DVec3; 3]],
) {
    let mut normal = DVec3::ZERO;
    let mut weighted = DVec3::ZERO;
    let mut area = 0.0;
    let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
    for &i in order.iter() {
        let p = &prims[i as usize];
        normal += p.normal;
        weighted += p.area * p.centroid;
        area += p.area;
        lo = lo.min(p.centroid);
        hi = hi.max(p.centroid);
    }
    let centre = if area > 0.0 {
        weighted / area
    } else {
        prims[order[0] as usize].centroid
    };
    let radius = order
        .iter()
        .flat_map(|&i| tris[i as usize])
        .map(|v| v.distance_squared(centre))
        .fold(0.0, f64::max)
        .sqrt();
    nodes[at] = Node {
        centre,
        radius,
        normal,
        left: start as u32,
        count: order.len() as u32,
    };
    if order.len() <= LEAF {
        return;
    }
    let ext = hi - lo;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |&a, &b| {
        prims[a as usize].centroid[axis].total_cmp(&prims[b as usize].centroid[axis])
    });
    let left = nodes.len();
    nodes[at].left = left as u32;
    nodes[at].count = 0;
    let blank = nodes[at].clone();
    nodes.push(blank.clone());
    nodes.push(blank);
    let (a, b) = order.split_at_mut(mid);
    build(nodes, left, start, a, prims, tris);
    build(nodes, left + 1, start + mid, b, prims, tris);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit octahedron, outward, each face cut flat into 4^`level` triangles: enough of
    /// them that the hierarchy has far nodes.
    fn octahedron(level: u32) -> Vec<[DVec3; 3]> {
        let (x, y, z) = (DVec3::X, DVec3::Y, DVec3::Z);
        let mut tris = vec![];
        for sx in [1.0, -1.0] {
            for sy in [1.0, -1.0] {
                for sz in [1.0, -1.0] {
                    let t = [x * sx, y * sy, z * sz];
                    // Odd sign count flips the winding so every face points outward.
                    tris.push(if sx * sy * sz > 0.0 {
                        t
                    } else {
                        [t[0], t[2], t[1]]
                    });
                }
            }
        }
        for _ in 0..level {
            tris = tris
                .iter()
                .flat_map(|&[a, b, c]| {
                    let (ab, bc, ca) = ((a + b) / 2.0, (b + c) / 2.0, (c + a) / 2.0);
                    [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
                })
                .collect();
        }
        tris
    }

    #[test]
    fn winding_numbers_of_a_closed_mesh_and_the_far_field() {
        let tris = octahedron(3);
        let exact = |q: DVec3| {
            tris.iter().map(|t| solid_angle(t, q)).sum::<f64>() / (4.0 * std::f64::consts::PI)
        };
        let tree = WindingTree::new(tris.clone());
        assert!((exact(DVec3::ZERO) - 1.0).abs() < 1e-9);
        // First-order far field: a few per cent off, far from the 0.5 that decides the sign.
        let w = tree.winding_number(DVec3::ZERO);
        assert!((w - 1.0).abs() < 0.05, "{w}");
        for q in [
            DVec3::new(5.0, -3.0, 2.0),
            DVec3::new(0.1, 0.2, -0.3),
            DVec3::new(0.6, 0.6, 0.0),
            DVec3::new(0.0, 0.0, 1.2),
            DVec3::new(-0.3, 0.5, 0.1),
        ] {
            let (e, w) = (exact(q), tree.winding_number(q));
            assert!(e.abs() < 1e-9 || (e - 1.0).abs() < 1e-9, "{q}: {e}");
            assert!((w - e).abs() < 0.05, "{q}: {w} against {e}");
        }
        // Open the mesh at its top vertex: the winding number is about one half in the hole
        // (its rim is at z = 7/8) and still about 1 deep inside.
        let open: Vec<_> = tris
            .iter()
            .copied()
            .filter(|t| t.iter().all(|v| v.z < 0.99))
            .collect();
        assert_eq!(open.len(), tris.len() - 4);
        let tree = WindingTree::new(open);
        let w = tree.winding_number(DVec3::new(0.0, 0.0, 0.875));
        assert!(
            (w - 0.5).abs() < 0.1 && tree.winding_number(DVec3::ZERO) > 0.9,
            "{w}"
        );
    }
}
