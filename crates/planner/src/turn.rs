//! Planning with a turn cost: energy per 45 degrees of heading change, over (pixel, heading)
//! states, since turning on the spot or in an arc costs energy the grid model ignores.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use serde::{Deserialize, Serialize};

use crate::error::{Endpoint, PlanError};
use crate::map::{CostMap, check_turn_cost};
use crate::path::{Path, PathStats, PlannedPath};

/// A path's figures including turns.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TurnStats {
    /// Path length (m), as [`CostMap::evaluate`] gives it.
    pub length_m: f64,
    /// Driving plus turning energy (J).
    pub energy_j: f64,
    /// The turning part of `energy_j` (J): `turns_45` times the turn cost.
    pub turn_energy_j: f64,
    /// Total heading change in 45-degree steps.
    pub turns_45: u32,
}

/// 45-degree steps between two headings (0 to 4).
fn turn_steps(a: usize, b: usize) -> u32 {
    let d = a.abs_diff(b) as u32;
    d.min(8 - d)
}

impl CostMap {
    /// The least-energy path when every 45 degrees of heading change costs `turn_j` joules.
    /// The initial heading is free. `PlannedPath::cost` includes the turns; its `stats` are
    /// the driving figures alone (see [`CostMap::evaluate_with_turns`]).
    pub fn energy_path_with_turns(
        &self,
        start: (usize, usize),
        goal: (usize, usize),
        turn_j: f64,
    ) -> Result<PlannedPath, PlanError> {
        check_turn_cost(turn_j)?;
        let s = self.endpoint(Endpoint::Start, start)?;
        let g = self.endpoint(Endpoint::Goal, goal)?;
        let n = self.cells() * 8;
        let mut dist = vec![f64::INFINITY; n];
        let mut parent = vec![u32::MAX; n];
        let mut heap = BinaryHeap::new();
        let h = |i: usize| self.octile_m(self.cell(i), goal) * self.min_e;
        for d in 0..8 {
            dist[s * 8 + d] = 0.0;
            heap.push(Reverse((h(s).to_bits(), s * 8 + d)));
        }
        let mut expanded = 0;
        let mut reached = None;
        while let Some(Reverse((key, state))) = heap.pop() {
            let (i, heading) = (state / 8, state % 8);
            if key > (dist[state] + h(i)).to_bits() {
                continue;
            }
            expanded += 1;
            if i == g {
                reached = Some(state);
                break;
            }
            for d in 0..8 {
                let Some(j) = self.step(i, d) else { continue };
                let cand = dist[state]
                    + self.step_energy(i, j, d)
                    + turn_j * turn_steps(heading, d) as f64;
                let next = j * 8 + d;
                if cand < dist[next] {
                    dist[next] = cand;
                    parent[next] = state as u32;
                    heap.push(Reverse(((cand + h(j)).to_bits(), next)));
                }
            }
        }
        let Some(end) = reached else {
            return Err(PlanError::NoPath {
                from: start,
                to: goal,
            });
        };
        let mut cells = Vec::new();
        let mut state = end;
        loop {
            cells.push(self.cell(state / 8));
            let p = parent[state];
            if p == u32::MAX {
                break;
            }
            state = p as usize;
        }
        cells.reverse();
        let path = Path { cells };
        let stats = self.evaluate(&path)?;
        Ok(PlannedPath {
            path,
            stats,
            cost: dist[end],
            expanded,
        })
    }

    /// Length and energy of a path including `turn_j` joules per 45 degrees of heading change
    /// between consecutive moves.
    pub fn evaluate_with_turns(&self, path: &Path, turn_j: f64) -> Result<TurnStats, PlanError> {
        check_turn_cost(turn_j)?;
        let PathStats { length_m, energy_j } = self.evaluate(path)?;
        let headings: Vec<usize> = path
            .cells
            .windows(2)
            .filter_map(|w| CostMap::heading(w[0], w[1]))
            .collect();
        let turns_45: u32 = headings.windows(2).map(|w| turn_steps(w[0], w[1])).sum();
        let turn_energy_j = turns_45 as f64 * turn_j;
        Ok(TurnStats {
            length_m,
            energy_j: energy_j + turn_energy_j,
            turn_energy_j,
            turns_45,
        })
    }
}
