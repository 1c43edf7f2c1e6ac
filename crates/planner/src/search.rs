//! Dijkstra and A* over the pixel graph, and single-source cost fields.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use energymap_grid::Grid;

use crate::error::{Endpoint, PlanError};
use crate::map::{CostMap, STEP_PX, move_offsets, padded_cell};
use crate::path::{Path, PlannedPath};

/// Search strategy for a start-to-goal query; both return the same optimal energy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Algorithm {
    /// Plain Dijkstra, no heuristic: the same optimal energy as A*, with more nodes settled.
    Dijkstra,
    /// A* with the octile distance x the map's minimum e: admissible and consistent.
    #[default]
    AStar,
    /// Dijkstra from both ends at once, each on its own core, in lockstep rounds (the path
    /// does not depend on the threads' timing): the same optimal energy in less wall time on
    /// large maps.
    Bidirectional,
}

/// Energy-to-go from one start to every pixel, with the tree to recover any path.
#[derive(Debug, Clone)]
pub struct CostField {
    width: usize,
    height: usize,
    stride: usize,
    start: (usize, usize),
    dist: Vec<f64>,
    parent: Vec<u8>,
    heap_peak: usize,
}

pub(crate) const NO_PARENT: u8 = u8::MAX;

impl CostMap {
    /// The least-energy path from `start` to `goal` (pixels, x = column, y = row).
    pub fn energy_path(
        &self,
        start: (usize, usize),
        goal: (usize, usize),
        algorithm: Algorithm,
    ) -> Result<PlannedPath, PlanError> {
        let s = self.endpoint(Endpoint::Start, start)?;
        let g = self.endpoint(Endpoint::Goal, goal)?;
        let rate = self.min_e;
        let weight = |i: usize, j: usize, d: usize| self.step_energy(i, j, d);
        let run = match algorithm {
            Algorithm::Dijkstra => search(self, s, Some(g), weight, |_| 0.0),
            Algorithm::AStar => search(self, s, Some(g), weight, |i| {
                self.octile_m(self.cell(i), goal) * rate
            }),
            Algorithm::Bidirectional => return self.bidirectional_path(s, g, (start, goal)),
        };
        self.finish(run, start, goal)
    }

    /// The geometrically shortest path that avoids untraversable pixels: the baseline. A grid
    /// has many equally short paths; ties go to the least energy, so savings over this
    /// baseline are never inflated by an unlucky choice among them.
    pub fn shortest_path(
        &self,
        start: (usize, usize),
        goal: (usize, usize),
    ) -> Result<PlannedPath, PlanError> {
        let s = self.endpoint(Endpoint::Start, start)?;
        let g = self.endpoint(Endpoint::Goal, goal)?;
        let run = shortest_search(self, s, g, goal);
        self.finish(run, start, goal)
    }

    /// Energy-to-go from `start` to every reachable pixel.
    pub fn cost_field(&self, start: (usize, usize)) -> Result<CostField, PlanError> {
        let s = self.endpoint(Endpoint::Start, start)?;
        let run = search(self, s, None, |i, j, d| self.step_energy(i, j, d), |_| 0.0);
        Ok(CostField {
            width: self.width,
            height: self.height,
            stride: self.stride,
            start,
            dist: run.dist,
            parent: run.parent,
            heap_peak: run.heap_peak,
        })
    }

    /// A path along the parent tree of a search, evaluated on this map.
    pub(crate) fn finish(
        &self,
        run: Run,
        start: (usize, usize),
        goal: (usize, usize),
    ) -> Result<PlannedPath, PlanError> {
        let g = self.index(goal.0, goal.1);
        if !run.dist[g].is_finite() {
            return Err(PlanError::NoPath {
                from: start,
                to: goal,
            });
        }
        let path = trace(&run.parent, g, self.stride, &self.offsets);
        let stats = self.evaluate(&path)?;
        Ok(PlannedPath {
            path,
            stats,
            cost: run.dist[g],
            expanded: run.expanded,
        })
    }
}

impl CostField {
    /// The pixel the field was computed from.
    pub fn start(&self) -> (usize, usize) {
        self.start
    }

    /// Least energy (J) from the start to `(x, y)`; `None` if unreachable or outside.
    pub fn energy_to(&self, x: usize, y: usize) -> Option<f64> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let v = self.dist[(y + 1) * self.stride + x + 1];
        v.is_finite().then_some(v)
    }

    /// The least-energy path from the start to `goal`.
    pub fn path_to(&self, goal: (usize, usize)) -> Result<Path, PlanError> {
        if self.energy_to(goal.0, goal.1).is_none() {
            if goal.0 >= self.width || goal.1 >= self.height {
                return Err(PlanError::OutOfBounds {
                    which: Endpoint::Goal,
                    x: goal.0 as i64,
                    y: goal.1 as i64,
                    width: self.width,
                    height: self.height,
                });
            }
            return Err(PlanError::NoPath {
                from: self.start,
                to: goal,
            });
        }
        Ok(trace(
            &self.parent,
            (goal.1 + 1) * self.stride + goal.0 + 1,
            self.stride,
            &move_offsets(self.stride),
        ))
    }

    /// The field as a map (J), NaN where unreachable.
    pub fn to_grid(&self) -> Grid<f32> {
        Grid::from_fn(self.width, self.height, |x, y| {
            self.energy_to(x, y).map_or(f32::NAN, |v| v as f32)
        })
    }

    /// Bytes the field and its search used: distances, parents and the heap at its peak.
    pub fn memory_bytes(&self) -> usize {
        self.dist.len() * std::mem::size_of::<f64>()
            + self.parent.len()
            + self.heap_peak * Frontier::<u64>::ENTRY_BYTES
    }
}

/// The outcome of one search.
pub(crate) struct Run {
    pub dist: Vec<f64>,
    pub parent: Vec<u8>,
    pub heap_peak: usize,
    pub expanded: usize,
}

/// Dijkstra (or A* with `heuristic`) from `source` over edge weights `weight(i, j, heading)`;
/// stops when `target` is settled. Keys are non-negative f64 compared by their bit patterns,
/// which order the same way.
pub(crate) fn search(
    map: &CostMap,
    source: usize,
    target: Option<usize>,
    weight: impl Fn(usize, usize, usize) -> f64,
    heuristic: impl Fn(usize) -> f64,
) -> Run {
    let n = map.cells();
    let mut dist = vec![f64::INFINITY; n];
    let mut parent = vec![NO_PARENT; n];
    let mut heap = Frontier::new();
    let mut heap_peak = 0;
    let mut expanded = 0;
    dist[source] = 0.0;
    heap.push(heuristic(source).to_bits(), source);
    while let Some((key, i)) = heap.pop() {
        let g = dist[i];
        if key > (g + heuristic(i)).to_bits() {
            continue; // stale entry: a shorter way in was found after this one was pushed
        }
        expanded += 1;
        if Some(i) == target {
            break;
        }
        for d in 0..8 {
            let Some(j) = map.step(i, d) else { continue };
            let cand = g + weight(i, j, d);
            if cand < dist[j] {
                dist[j] = cand;
                parent[j] = d as u8;
                heap.push((cand + heuristic(j)).to_bits(), j);
            }
        }
        heap_peak = heap_peak.max(heap.len());
    }
    Run {
        dist,
        parent,
        heap_peak,
        expanded,
    }
}

/// A* on length with energy as the tie-break, both exact: a path's length is counted in
/// straight and diagonal steps, so equally short paths have bit-equal lengths (a + b sqrt 2
/// takes one value per count), and the queue orders nodes by (length + octile heuristic,
/// energy). That order settles each node once with its least-energy shortest path, where a
/// float length with a tolerance would re-expand nodes each time a tie lowered their energy.
fn shortest_search(map: &CostMap, source: usize, target: usize, goal: (usize, usize)) -> Run {
    let n = map.cells();
    let mut steps = vec![u64::MAX; n];
    let mut energy = vec![f64::INFINITY; n];
    let mut parent = vec![NO_PARENT; n];
    let mut closed = vec![false; n];
    let mut heap = Frontier::new();
    let (mut heap_peak, mut expanded) = (0, 0);
    let key = |i: usize, counts: u64, e: f64| {
        let (hx, hy) = map.cell(i);
        let (dx, dy) = (hx.abs_diff(goal.0) as u64, hy.abs_diff(goal.1) as u64);
        let to_go = ((dx.max(dy) - dx.min(dy)) << 32) + dx.min(dy);
        (length_px(counts + to_go).to_bits(), e.to_bits())
    };
    steps[source] = 0;
    energy[source] = 0.0;
    heap.push(key(source, 0, 0.0), source);
    while let Some((_, i)) = heap.pop() {
        if std::mem::replace(&mut closed[i], true) {
            continue; // settled already: a later entry of a node whose label improved
        }
        expanded += 1;
        if i == target {
            break;
        }
        for (d, &step_px) in STEP_PX.iter().enumerate() {
            let Some(j) = map.step(i, d) else { continue };
            let counts = steps[i] + if step_px == 1.0 { 1 << 32 } else { 1 };
            let e = energy[i] + map.step_energy(i, j, d);
            let (l, lj) = (length_px(counts), length_px(steps[j]));
            if !closed[j] && (l < lj || (counts == steps[j] && e < energy[j])) {
                steps[j] = counts;
                energy[j] = e;
                parent[j] = d as u8;
                heap.push(key(j, counts, e), j);
            }
        }
        heap_peak = heap_peak.max(heap.len());
    }
    let dist = steps
        .into_iter()
        .map(|c| {
            if c == u64::MAX {
                f64::INFINITY
            } else {
                length_px(c) * map.gsd_m
            }
        })
        .collect();
    Run {
        dist,
        parent,
        heap_peak,
        expanded,
    }
}

/// The length (px) of `counts` steps: straight ones in the high 32 bits, diagonal ones in the
/// low; `u64::MAX` (unreached) is infinite.
fn length_px(counts: u64) -> f64 {
    if counts == u64::MAX {
        return f64::INFINITY;
    }
    (counts >> 32) as f64 + (counts & u64::from(u32::MAX)) as f64 * std::f64::consts::SQRT_2
}

/// The open set of a search: a binary heap of (key, node), least key first (ties to the
/// lower node, so the order is deterministic). Keys are non-negative f64s as bit patterns,
/// which order the same way, or tuples of them.
pub(crate) struct Frontier<K: Ord + Copy> {
    heap: BinaryHeap<Reverse<(K, usize)>>,
}

impl<K: Ord + Copy> Frontier<K> {
    /// Bytes one entry takes, for the memory figures.
    pub(crate) const ENTRY_BYTES: usize = std::mem::size_of::<Reverse<(K, usize)>>();

    pub(crate) fn new() -> Self {
        Self {
            heap: BinaryHeap::new(),
        }
    }

    pub(crate) fn push(&mut self, key: K, node: usize) {
        self.heap.push(Reverse((key, node)));
    }

    /// The entry of least key.
    pub(crate) fn pop(&mut self) -> Option<(K, usize)> {
        self.heap.pop().map(|Reverse(entry)| entry)
    }

    pub(crate) fn len(&self) -> usize {
        self.heap.len()
    }
}

/// Follows parent headings back from `goal` and returns the path from the source.
pub(crate) fn trace(parent: &[u8], goal: usize, stride: usize, offsets: &[isize; 8]) -> Path {
    let mut cells = Vec::new();
    let mut i = goal;
    loop {
        cells.push(padded_cell(i, stride));
        let d = parent[i];
        if d == NO_PARENT {
            break;
        }
        i = (i as isize - offsets[d as usize]) as usize;
    }
    cells.reverse();
    Path { cells }
}
