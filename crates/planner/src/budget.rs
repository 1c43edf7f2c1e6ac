//! The shortest path within an energy budget (resource-constrained shortest path): exact by
//! Pareto label setting on small maps, Lagrangian relaxation (LARAC) with a reported
//! optimality gap on large ones.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::error::{Endpoint, PlanError};
use crate::map::{CostMap, STEP_PX, padded_cell};
use crate::path::{Path, PlannedPath};
use crate::search::search;

/// A budget-constrained path and how close to optimal it is known to be.
#[derive(Debug, Clone, PartialEq)]
pub struct BudgetPath {
    /// The path with its length and energy; its `cost` is the length (m), the objective here.
    pub planned: PlannedPath,
    /// The energy budget (J) it was planned within.
    pub budget_j: f64,
    /// A proven lower bound on the shortest feasible length (m).
    pub lower_bound_m: f64,
    /// (length - lower bound) / lower bound; 0 when proven optimal.
    pub gap: f64,
    /// Lagrangian iterations, or labels created by the exact search.
    pub iterations: usize,
}

/// Default cap on labels of the exact search (memory stays around 100 MB).
pub const DEFAULT_LABEL_LIMIT: usize = 4_000_000;

impl CostMap {
    /// The shortest path whose energy is at most `budget_j`, exactly. Labels carry (length,
    /// energy); dominated ones are dropped and none is kept that cannot reach the goal within
    /// the budget. Fails with [`PlanError::LabelLimit`] past `label_limit` labels.
    pub fn shortest_within_budget_exact(
        &self,
        start: (usize, usize),
        goal: (usize, usize),
        budget_j: f64,
        label_limit: usize,
    ) -> Result<BudgetPath, PlanError> {
        let (s, g) = self.budget_endpoints(start, goal, budget_j)?;
        // Least energy from every pixel to the goal (the graph is symmetric).
        let to_goal = search(self, g, None, |i, j, d| self.step_energy(i, j, d), |_| 0.0).dist;
        let minimum = to_goal[s];
        if !minimum.is_finite() {
            return Err(PlanError::NoPath {
                from: start,
                to: goal,
            });
        }
        if minimum > budget_j {
            return Err(PlanError::BudgetBelowMinimum {
                budget: budget_j,
                minimum,
            });
        }
        let limit = budget_j * (1.0 + 1e-12);
        let h = |i: usize| self.octile_m(self.cell(i), goal);
        let mut labels: Vec<Label> = vec![Label {
            node: s,
            len: 0.0,
            energy: 0.0,
            prev: u32::MAX,
            alive: true,
        }];
        let mut at: Vec<Vec<u32>> = vec![Vec::new(); self.cells()];
        at[s].push(0);
        let mut heap = BinaryHeap::new();
        heap.push(Reverse((h(s).to_bits(), 0u32)));
        while let Some(Reverse((_, id))) = heap.pop() {
            let l = labels[id as usize];
            if !l.alive {
                continue;
            }
            if l.node == g {
                let path = unwind(&labels, id, self.stride);
                let stats = self.evaluate(&path)?;
                return Ok(BudgetPath {
                    planned: PlannedPath {
                        path,
                        stats,
                        cost: l.len,
                        expanded: labels.len(),
                    },
                    budget_j,
                    lower_bound_m: l.len,
                    gap: 0.0,
                    iterations: labels.len(),
                });
            }
            for (d, step_px) in STEP_PX.iter().enumerate() {
                let Some(j) = self.step(l.node, d) else {
                    continue;
                };
                let len = l.len + step_px * self.gsd_m;
                let energy = l.energy + self.step_energy(l.node, j, d);
                if energy + to_goal[j] > limit {
                    continue;
                }
                let dominated = at[j].iter().any(|&k| {
                    let o = &labels[k as usize];
                    o.len <= len && o.energy <= energy
                });
                if dominated {
                    continue;
                }
                at[j].retain(|&k| {
                    let o = &mut labels[k as usize];
                    let keep = !(len <= o.len && energy <= o.energy);
                    o.alive &= keep;
                    keep
                });
                if labels.len() >= label_limit {
                    return Err(PlanError::LabelLimit { limit: label_limit });
                }
                let nid = labels.len() as u32;
                labels.push(Label {
                    node: j,
                    len,
                    energy,
                    prev: id,
                    alive: true,
                });
                at[j].push(nid);
                heap.push(Reverse(((len + h(j)).to_bits(), nid)));
            }
        }
        Err(PlanError::NoPath {
            from: start,
            to: goal,
        })
    }

    /// The shortest path within `budget_j` by LARAC: minimise length + lambda x energy, moving
    /// lambda between a too-costly and a feasible path until they meet. Returns the best
    /// feasible path with the Lagrangian lower bound and the gap it leaves.
    pub fn shortest_within_budget_larac(
        &self,
        start: (usize, usize),
        goal: (usize, usize),
        budget_j: f64,
    ) -> Result<BudgetPath, PlanError> {
        self.budget_endpoints(start, goal, budget_j)?;
        let mut short = self.shortest_path(start, goal)?;
        if short.stats.energy_j <= budget_j {
            let lb = short.stats.length_m;
            short.cost = lb;
            return Ok(BudgetPath {
                planned: short,
                budget_j,
                lower_bound_m: lb,
                gap: 0.0,
                iterations: 0,
            });
        }
        let mut feasible = self.energy_path(start, goal, crate::Algorithm::AStar)?;
        if feasible.stats.energy_j > budget_j {
            return Err(PlanError::BudgetBelowMinimum {
                budget: budget_j,
                minimum: feasible.stats.energy_j,
            });
        }
        let mut lower = short.stats.length_m;
        let mut iterations = 0;
        let (s, g) = (self.index(start.0, start.1), self.index(goal.0, goal.1));
        while iterations < 64 {
            iterations += 1;
            let de = feasible.stats.energy_j - short.stats.energy_j;
            if de >= 0.0 {
                break;
            }
            let lambda = (short.stats.length_m - feasible.stats.length_m) / de;
            let gsd = self.gsd_m;
            let run = search(
                self,
                s,
                Some(g),
                |i, j, d| STEP_PX[d] * gsd + lambda * self.step_energy(i, j, d),
                |i| self.octile_m(self.cell(i), goal) * (1.0 + lambda * self.min_e),
            );
            let r = self.finish(run, start, goal)?;
            let value = |p: &PlannedPath| p.stats.length_m + lambda * p.stats.energy_j;
            lower = lower.max(value(&r) - lambda * budget_j);
            if value(&r) >= value(&short) * (1.0 - 1e-12) {
                break;
            }
            if r.stats.energy_j <= budget_j {
                feasible = r;
            } else {
                short = r;
            }
        }
        let len = feasible.stats.length_m;
        let lower = lower.min(len);
        // The objective of a budget search is length.
        feasible.cost = len;
        Ok(BudgetPath {
            gap: (len - lower) / lower.max(f64::MIN_POSITIVE),
            planned: feasible,
            budget_j,
            lower_bound_m: lower,
            iterations,
        })
    }

    fn budget_endpoints(
        &self,
        start: (usize, usize),
        goal: (usize, usize),
        budget_j: f64,
    ) -> Result<(usize, usize), PlanError> {
        if !(budget_j.is_finite() && budget_j > 0.0) {
            return Err(PlanError::InvalidBudget(budget_j));
        }
        Ok((
            self.endpoint(Endpoint::Start, start)?,
            self.endpoint(Endpoint::Goal, goal)?,
        ))
    }
}

#[derive(Debug, Clone, Copy)]
struct Label {
    node: usize,
    len: f64,
    energy: f64,
    prev: u32,
    alive: bool,
}

fn unwind(labels: &[Label], mut id: u32, stride: usize) -> Path {
    let mut cells = Vec::new();
    while id != u32::MAX {
        let l = labels[id as usize];
        cells.push(padded_cell(l.node, stride));
        id = l.prev;
    }
    cells.reverse();
    Path { cells }
}
