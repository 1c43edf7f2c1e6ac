//! The energy-optimal path by two Dijkstra searches at once, one from each end, each on its own
//! core. The graph is symmetric (a move costs its length times the mean e of its two pixels,
//! and the corner rule reads the same both ways), so the search from the goal is the same
//! search. They run in lockstep rounds: each settles up to [`ROUND`] nodes, then both compare
//! what they settled with the other's labels, so the path found does not depend on the
//! threads' timing.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::error::PlanError;
use crate::map::CostMap;
use crate::path::{Path, PlannedPath};
use crate::search::{NO_PARENT, trace};

/// Nodes each side settles between two comparisons: enough that the rounds' overhead is
/// negligible, few enough that the searches stop soon after they could.
const ROUND: usize = 8192;

impl CostMap {
    /// The least-energy path from `start` to `goal`, as [`Self::energy_path`] finds it, with
    /// the two ends searched at once: [`crate::Algorithm::Bidirectional`].
    pub(crate) fn bidirectional_path(
        &self,
        s: usize,
        g: usize,
        (start, goal): ((usize, usize), (usize, usize)),
    ) -> Result<PlannedPath, PlanError> {
        let mut sides = [Side::new(self, s), Side::new(self, g)];
        // The best meeting so far: (energy bits, forward node, backward node).
        let mut best: Option<(u64, usize, usize)> = None;
        loop {
            let [f, b] = &mut sides;
            rayon::join(|| f.settle(self), || b.settle(self));
            let [f, b] = &sides;
            let (from_f, from_b) = rayon::join(|| f.meet(self, b), || b.meet(self, f));
            // A meeting found from the backward side is (its node, the forward node).
            let from_b = from_b.map(|(c, v, u)| (c, u, v));
            for m in [from_f, from_b].into_iter().flatten() {
                best = Some(best.map_or(m, |b| b.min(m)));
            }
            let (Some(tf), Some(tb)) = (f.top(), b.top()) else {
                break;
            };
            if best.is_some_and(|(c, _, _)| tf + tb >= f64::from_bits(c)) {
                break;
            }
        }
        let Some((cost, u, v)) = best else {
            return Err(PlanError::NoPath {
                from: start,
                to: goal,
            });
        };
        let [f, b] = &sides;
        let mut cells = trace(&f.parent, u, self.stride, &self.offsets).cells;
        let mut back = trace(&b.parent, v, self.stride, &self.offsets).cells;
        back.reverse();
        if u == v {
            back.remove(0);
        }
        cells.extend(back);
        let path = Path { cells };
        let stats = self.evaluate(&path)?;
        Ok(PlannedPath {
            path,
            stats,
            cost: f64::from_bits(cost),
            expanded: f.expanded + b.expanded,
        })
    }
}

/// One end's Dijkstra: labels, parents, its queue and the nodes it settled last round.
struct Side {
    dist: Vec<f64>,
    parent: Vec<u8>,
    /// One bit per node: labelled (reached) at all, so the other side reads a small array
    /// before it reads a distance.
    reached: Vec<u64>,
    heap: BinaryHeap<Reverse<(u64, usize)>>,
    settled: Vec<usize>,
    expanded: usize,
}

impl Side {
    fn new(map: &CostMap, source: usize) -> Self {
        let n = map.cells();
        let mut side = Self {
            dist: vec![f64::INFINITY; n],
            parent: vec![NO_PARENT; n],
            reached: vec![0; n.div_ceil(64)],
            heap: BinaryHeap::new(),
            settled: Vec::with_capacity(ROUND),
            expanded: 0,
        };
        side.dist[source] = 0.0;
        side.mark(source);
        side.heap.push(Reverse((0, source)));
        side
    }

    fn mark(&mut self, i: usize) {
        self.reached[i / 64] |= 1 << (i % 64);
    }

    fn has(&self, i: usize) -> bool {
        self.reached[i / 64] & (1 << (i % 64)) != 0
    }

    /// The least key queued: no unsettled node lies nearer this side's end.
    fn top(&self) -> Option<f64> {
        self.heap.peek().map(|Reverse((k, _))| f64::from_bits(*k))
    }

    /// Settles up to [`ROUND`] nodes.
    fn settle(&mut self, map: &CostMap) {
        self.settled.clear();
        while self.settled.len() < ROUND {
            let Some(Reverse((key, i))) = self.heap.pop() else {
                break;
            };
            let g = self.dist[i];
            if key > g.to_bits() {
                continue; // stale entry
            }
            self.expanded += 1;
            self.settled.push(i);
            for d in 0..8 {
                let Some(j) = map.step(i, d) else { continue };
                let cand = g + map.step_energy(i, j, d);
                if cand < self.dist[j] {
                    self.dist[j] = cand;
                    self.parent[j] = d as u8;
                    self.mark(j);
                    self.heap.push(Reverse((cand.to_bits(), j)));
                }
            }
        }
    }

    /// The cheapest path through a node this side settled last round and the other side's
    /// label on it or on a neighbour: (energy bits, this side's node, the other's node).
    /// Ties go to the lower nodes, so the meeting is the same whatever the timing.
    fn meet(&self, map: &CostMap, other: &Side) -> Option<(u64, usize, usize)> {
        let mut best: Option<(u64, usize, usize)> = None;
        let mut offer = |c: f64, u: usize, v: usize| {
            let m = (c.to_bits(), u, v);
            best = Some(best.map_or(m, |b| b.min(m)));
        };
        for &u in &self.settled {
            let g = self.dist[u];
            if other.has(u) {
                offer(g + other.dist[u], u, u);
            }
            for d in 0..8 {
                let Some(v) = map.step(u, d) else { continue };
                if other.has(v) {
                    offer(g + map.step_energy(u, v, d) + other.dist[v], u, v);
                }
            }
        }
        best
    }
}
