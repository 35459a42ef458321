//! A static nearest-neighbour tree for BPS queries: a k-d tree whose nodes
//! keep the **tight** bounding box of their points.
//!
//! BPS queries are unusual for a k-d tree: most basis points lie far (tens of
//! centimetres) from the object's surface, so the nearest-neighbour ball is
//! large. A classic k-d tree bounds a node by its split planes only; those
//! cells extend through the empty space around a surface mesh and the large
//! ball overlaps hundreds of them (on the 50k-vertex mesh of `benches/bps.rs`
//! kiddo 5's `ImmutableKdTree` took ~30 ms and scipy's `cKDTree` ~45 ms per
//! 1024 queries, against ~5 ms here, all on the same loaded machine).
//! Tight boxes hug the surface patch of each leaf, so pruning by the distance
//! to the box works at any query distance. Queries can also start from a
//! known candidate (the previous frame's answer), which bounds the search
//! from the first node on.
//!
//! Leaves are large (128 points) because scanning a leaf is a vectorised
//! loop over coordinate arrays while visiting a node is a dependent,
//! branchy load; 64–256 measured alike, 8–32 about 1.5× slower.

use glam::Vec3;

/// Most points per leaf (see the module docs for the choice).
const LEAF_SIZE: usize = 128;

/// One node: its tight box and either two children or a range of points.
#[derive(Debug, Clone, Copy)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// Leaf: first point; inner node: index of the first child (the second
    /// child follows it).
    start: u32,
    /// Leaf: number of points (> 0); inner node: 0.
    count: u32,
}

/// The tree over a fixed point set.
#[derive(Debug, Clone)]
pub(crate) struct NearestTree {
    nodes: Vec<Node>,
    /// Point coordinates in leaf order, one array per axis (so that a leaf
    /// scan vectorises). `[N]` each
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
    /// Original index of each point in leaf order. `[N]`
    indices: Vec<u32>,
}

/// The nearest point found: its index in the input slice and squared distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Nearest {
    pub index: u32,
    pub distance_squared: f32,
}

impl NearestTree {
    /// Builds the tree (median split on the longest axis of each box).
    /// `points` must be non-empty, finite and fewer than `u32::MAX`.
    pub(crate) fn new(points: &[Vec3]) -> Self {
        let mut order: Vec<u32> = (0..points.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * points.len() / LEAF_SIZE + 1);
        nodes.push(Node {
            min: Vec3::ZERO,
            max: Vec3::ZERO,
            start: 0,
            count: 0,
        });
        let mut pending = vec![(0usize, 0usize, points.len())];
        while let Some((node, lo, hi)) = pending.pop() {
            let slice = &mut order[lo..hi];
            let (min, max) = bounds(points, slice);
            nodes[node].min = min;
            nodes[node].max = max;
            if hi - lo <= LEAF_SIZE {
                nodes[node].start = lo as u32;
                nodes[node].count = (hi - lo) as u32;
                continue;
            }
            let axis = (max - min).max_position();
            let mid = (hi - lo) / 2;
            slice.select_nth_unstable_by(mid, |a, b| {
                points[*a as usize][axis].total_cmp(&points[*b as usize][axis])
            });
            let first_child = nodes.len();
            for _ in 0..2 {
                nodes.push(Node {
                    min: Vec3::ZERO,
                    max: Vec3::ZERO,
                    start: 0,
                    count: 0,
                });
            }
            nodes[node].start = first_child as u32;
            pending.push((first_child, lo, lo + mid));
            pending.push((first_child + 1, lo + mid, hi));
        }
        let axis = |k: usize| order.iter().map(|i| points[*i as usize][k]).collect();
        Self {
            nodes,
            xs: axis(0),
            ys: axis(1),
            zs: axis(2),
            indices: order,
        }
    }

    /// The nearest point to `query`. `hint` is any point index (e.g. the
    /// previous frame's answer); it only makes the search faster.
    pub(crate) fn nearest(&self, query: Vec3, hint: Option<(u32, Vec3)>) -> Nearest {
        let mut best = match hint {
            Some((index, point)) => Nearest {
                index,
                distance_squared: point.distance_squared(query),
            },
            None => Nearest {
                index: self.indices[0],
                distance_squared: f32::INFINITY,
            },
        };
        // Depth-first, nearer child first. Median splits halve every node, so
        // the depth is at most log2(u32::MAX) = 32 and at most one pending
        // sibling per level sits on the stack: 64 entries never overflow.
        let mut stack: [(u32, f32); 64] = [(0, 0.0); 64];
        let mut top = 1usize;
        stack[0] = (0, box_distance_squared(&self.nodes[0], query));
        while top > 0 {
            top -= 1;
            let (node_index, box_d2) = stack[top];
            if box_d2 >= best.distance_squared {
                continue;
            }
            let node = &self.nodes[node_index as usize];
            if node.count > 0 {
                let start = node.start as usize;
                let end = start + node.count as usize;
                self.scan_leaf(start, end, query, &mut best);
                continue;
            }
            let a = node.start;
            let b = a + 1;
            let da = box_distance_squared(&self.nodes[a as usize], query);
            let db = box_distance_squared(&self.nodes[b as usize], query);
            let (near, near_d2, far, far_d2) = if da <= db {
                (a, da, b, db)
            } else {
                (b, db, a, da)
            };
            if far_d2 < best.distance_squared && top < stack.len() {
                stack[top] = (far, far_d2);
                top += 1;
            }
            if near_d2 < best.distance_squared && top < stack.len() {
                stack[top] = (near, near_d2);
                top += 1;
            }
        }
        best
    }
}

impl NearestTree {
    /// Updates `best` with the points `start..end` (one leaf). Distances and
    /// their minimum first, in independent lanes so that the loop
    /// vectorises; the index only when the leaf improves on `best`, which is
    /// rare once the search is warm.
    #[inline]
    fn scan_leaf(&self, start: usize, end: usize, query: Vec3, best: &mut Nearest) {
        const LANES: usize = 8;
        let (xs, ys, zs) = (
            &self.xs[start..end],
            &self.ys[start..end],
            &self.zs[start..end],
        );
        let d2 = |x: f32, y: f32, z: f32| {
            let (dx, dy, dz) = (x - query.x, y - query.y, z - query.z);
            dx * dx + dy * dy + dz * dz
        };
        let (x8, x_rest) = xs.as_chunks::<LANES>();
        let (y8, y_rest) = ys.as_chunks::<LANES>();
        let (z8, z_rest) = zs.as_chunks::<LANES>();
        let mut lanes = [f32::INFINITY; LANES];
        for ((x, y), z) in x8.iter().zip(y8).zip(z8) {
            for i in 0..LANES {
                let d = d2(x[i], y[i], z[i]);
                lanes[i] = if d < lanes[i] { d } else { lanes[i] };
            }
        }
        for ((x, y), z) in x_rest.iter().zip(y_rest).zip(z_rest) {
            let d = d2(*x, *y, *z);
            lanes[0] = if d < lanes[0] { d } else { lanes[0] };
        }
        let leaf_min = lanes.iter().copied().fold(f32::INFINITY, f32::min);
        if leaf_min < best.distance_squared {
            // The first point at that distance (the same arithmetic, so it
            // compares equal).
            let k = (0..xs.len())
                .find(|k| d2(xs[*k], ys[*k], zs[*k]) == leaf_min)
                .unwrap_or(0);
            *best = Nearest {
                index: self.indices[start + k],
                distance_squared: leaf_min,
            };
        }
    }
}

fn bounds(points: &[Vec3], order: &[u32]) -> (Vec3, Vec3) {
    order.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), i| (lo.min(points[*i as usize]), hi.max(points[*i as usize])),
    )
}

/// Squared distance from `q` to the node's box (0 inside).
fn box_distance_squared(node: &Node, q: Vec3) -> f32 {
    let outside = (node.min - q).max(q - node.max).max(Vec3::ZERO);
    outside.length_squared()
}
