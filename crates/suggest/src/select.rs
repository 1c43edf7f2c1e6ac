//! The greedy rounds: from the robot's position, cost every candidate, choose one by the rule,
//! drive to it, update the expected-error field, repeat until K legs or nothing fits.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use energymap_planner::CostField;

use crate::SuggestError;
use crate::candidates::Candidate;
use crate::field::{ErrorField, Rect, Taken, mostly_taken};
use crate::groups::{GroupCounts, Pools};
use crate::travel::{Drive, Travel};
use crate::types::{Leg, Rule, Suggestion, Unit};

/// Exact-cost refusals (a candidate whose estimated cost fits but whose driven path does not)
/// tolerated per round before the round gives up.
const MAX_TRIES: usize = 64;

/// Everything fixed across rounds.
pub(crate) struct Planner<'a> {
    pub rule: Rule,
    pub count: usize,
    pub travel: Travel,
    pub cands: Vec<Candidate>,
    pub width: usize,
    pub height: usize,
    pub budget: f64,
    pub budget_unit: Unit,
    /// The unit travel paths minimise: the gain rule's `per`, else the budget's.
    pub travel_unit: Unit,
    pub reach: usize,
    pub reduction: f64,
    /// Each candidate's pixels per group, when the belief has groups.
    pub groups: Option<&'a GroupCounts>,
}

/// What changes from round to round.
struct State {
    pos: (usize, usize),
    spent: f64,
    legs: Vec<Leg>,
    /// u by the neighbourhood model: the gain rule's field and every rule's report.
    model: ErrorField,
    /// u with only the chosen pixels zeroed: the max-uncertainty rule's field.
    own_field: Option<ErrorField>,
    /// The class-level share of u per group, when the belief has groups.
    pools: Option<Pools>,
    taken: Taken,
    /// Candidates out for good: proposed, mostly taken, or unreachable from the start.
    dead: Vec<bool>,
    rng: Option<ChaCha8Rng>,
    /// This round's reachable candidates, in candidate order.
    evals: Vec<Eval>,
}

/// One candidate costed from the current position.
#[derive(Debug, Clone, Copy)]
struct Eval {
    idx: usize,
    reversed: bool,
    /// Travel in the budget's unit (a lower bound where travel follows the other unit).
    travel_b: f64,
    /// Travel and transect in the travel unit.
    cost_t: f64,
    /// Travel and transect in the budget's unit (as `travel_b`).
    cost_b: f64,
    /// u over its own pixels, and over its box, on the rule's field.
    own: f64,
    boxed: f64,
    /// The group pools' gain (0 without groups, and for the rules other than gain).
    group: f64,
    /// Its pixels already taken.
    overlap: usize,
    affordable: bool,
}

impl Planner<'_> {
    /// Runs the rounds from `start` on the field `model` with the measured pixels `taken`.
    pub fn run(
        &self,
        start: (usize, usize),
        model: ErrorField,
        pools: Option<Pools>,
        taken: Taken,
    ) -> Result<Suggestion, SuggestError> {
        let before = model.total() + pools.as_ref().map_or(0.0, Pools::total);
        let mut st = State {
            pos: start,
            spent: 0.0,
            legs: Vec::with_capacity(self.count),
            own_field: matches!(self.rule, Rule::MaxUncertainty).then(|| model.clone()),
            model,
            pools,
            taken,
            dead: vec![false; self.cands.len()],
            rng: match self.rule {
                Rule::Random { seed } => Some(ChaCha8Rng::seed_from_u64(seed)),
                _ => None,
            },
            evals: Vec::new(),
        };
        while st.legs.len() < self.count && self.round(&mut st)? {}
        let (metres, joules) = st.legs.iter().fold((0.0, 0.0), |(m, j), l| {
            (
                m + (l.travel_m + l.transect_m),
                j + (l.travel_j + l.transect_j),
            )
        });
        Ok(Suggestion {
            metres,
            joules,
            expected_error_before: before,
            expected_error_after: st.model.total() + st.pools.as_ref().map_or(0.0, Pools::total),
            legs: st.legs,
        })
    }

    /// One round; `false` when nothing fits any more.
    fn round(&self, st: &mut State) -> Result<bool, SuggestError> {
        let field_t = self.travel.field(self.travel_unit, st.pos)?;
        let field_b = if self.budget_unit == self.travel_unit {
            None
        } else {
            Some(self.travel.field(self.budget_unit, st.pos)?)
        };
        self.evaluate(st, &field_t, field_b.as_ref());
        // The cheapest refused leg, exactly costed: (travel, transect) in the budget's unit.
        let mut refused: Option<(f64, f64)> = None;
        for _ in 0..MAX_TRIES {
            let Some(k) = self.choose(st) else { break };
            let e = st.evals[k];
            let drive = self
                .travel
                .drive(&field_t, &self.cands[e.idx], e.reversed)?;
            if st.spent + drive.total(self.budget_unit) <= self.budget {
                self.commit(st, e, drive);
                return Ok(true);
            }
            st.evals[k].affordable = false;
            let part = self.parts(&drive);
            if refused.is_none_or(|r| part.0 + part.1 < r.0 + r.1) {
                refused = Some(part);
            }
        }
        if st.legs.is_empty() {
            return Err(self.nothing_fits(st, refused));
        }
        Ok(false)
    }

    /// Costs every live candidate from the current position into `st.evals`.
    fn evaluate(&self, st: &mut State, field_t: &CostField, field_b: Option<&CostField>) {
        let sel = st.own_field.as_ref().unwrap_or(&st.model);
        let scored = !matches!(self.rule, Rule::Random { .. });
        // Only the gain rule looks past a transect's own pixels.
        let boxes = matches!(self.rule, Rule::Gain { .. }) && self.reduction > 0.0;
        let boxes_or_groups = matches!(self.rule, Rule::Gain { .. });
        st.evals.clear();
        for (idx, c) in self.cands.iter().enumerate() {
            if st.dead[idx] {
                continue;
            }
            let own = c.own();
            let overlap = st.taken.count(&own);
            let (a, b) = (c.first(), c.last());
            let ends = (field_t.energy_to(a.0, a.1), field_t.energy_to(b.0, b.1));
            let (travel_t, reversed) = match ends {
                (Some(f), Some(r)) if r < f => (r, true),
                (Some(f), _) => (f, false),
                (None, Some(r)) => (r, true),
                (None, None) => (f64::NAN, false),
            };
            if travel_t.is_nan() || mostly_taken(overlap, c.length as usize) {
                st.dead[idx] = true; // stays so: the robot never leaves the start's component
                continue;
            }
            let entry = if reversed { b } else { a };
            let travel_b = field_b.map_or(Some(travel_t), |f| f.energy_to(entry.0, entry.1));
            let Some(travel_b) = travel_b else {
                continue; // not reached: both fields share the walls
            };
            let cost_b = travel_b + c.cost(self.budget_unit);
            let (own_sum, boxed) = if scored {
                let boxed = own.grown(self.reach, self.width, self.height);
                (sel.sum(&own), if boxes { sel.sum(&boxed) } else { 0.0 })
            } else {
                (0.0, 0.0)
            };
            let group = match (&st.pools, self.groups) {
                (Some(p), Some(g)) if boxes_or_groups => p.gain(g.of(idx)),
                _ => 0.0,
            };
            st.evals.push(Eval {
                idx,
                reversed,
                travel_b,
                cost_t: travel_t + c.cost(self.travel_unit),
                cost_b,
                own: own_sum,
                boxed,
                group,
                overlap,
                affordable: st.spent + cost_b <= self.budget,
            });
        }
    }

    /// The index into `st.evals` of the rule's choice among the affordable candidates.
    fn choose(&self, st: &mut State) -> Option<usize> {
        let affordable = st.evals.iter().enumerate().filter(|(_, e)| e.affordable);
        match self.rule {
            Rule::Random { .. } => {
                let n = affordable.clone().count();
                let rng = st
                    .rng
                    .as_mut()
                    .expect("the random rule seeds its generator");
                (n > 0).then(|| rng.random_range(0..n)).and_then(|r| {
                    let mut affordable = affordable;
                    affordable.nth(r).map(|(k, _)| k)
                })
            }
            Rule::MaxUncertainty => best(affordable.map(|(k, e)| (e.own, k))),
            Rule::Gain { lookahead, .. } => {
                if lookahead == 0 || st.legs.len() + 1 >= self.count {
                    best(affordable.map(|(k, e)| (ratio(self.gain(e), e.cost_t), k)))
                } else {
                    self.look_ahead(st, lookahead)
                }
            }
        }
    }

    /// Among the `n` best candidates by ratio, the one whose best second pick after it gives
    /// the best combined ratio.
    fn look_ahead(&self, st: &State, n: usize) -> Option<usize> {
        let mut top: Vec<(f64, usize)> = st
            .evals
            .iter()
            .enumerate()
            .filter(|(_, e)| e.affordable)
            .map(|(k, e)| (ratio(self.gain(e), e.cost_t), k))
            .collect();
        let order = |a: &(f64, usize), b: &(f64, usize)| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1));
        if top.len() > n {
            top.select_nth_unstable_by(n - 1, order);
            top.truncate(n);
        }
        top.sort_unstable_by_key(|&(_, k)| k); // ties of the combined ratio go to the first
        best(top.iter().map(|&(_, k)| (self.pair_score(st, k), k)))
    }

    /// (g1 + g2) / (c1 + c2) for the first pick `st.evals[k]` and the best second pick after
    /// it: its gain on u updated by the first, travel from the first's exit as the straight
    /// line times a rate (no search); g1 / c1 when no second pick fits.
    fn pair_score(&self, st: &State, k: usize) -> f64 {
        let e1 = &st.evals[k];
        let c1 = &self.cands[e1.idx];
        let g1 = self.gain(e1);
        let (p1, b1) = self.rects(c1);
        let (_, exit) = c1.ends(e1.reversed);
        let left = self.budget - st.spent - e1.cost_b;
        let (rate_t, rate_b) = (
            self.travel.rate_per_px(self.travel_unit),
            self.travel.rate_per_px(self.budget_unit),
        );
        let r = self.reduction;
        let field = st.own_field.as_ref().unwrap_or(&st.model);
        let removed = |region: &Rect| field.removed_by(region, &p1, &b1, r);
        let mut best_score: Option<f64> = None;
        for (j, e2) in st.evals.iter().enumerate() {
            let c2 = &self.cands[e2.idx];
            let (p2, b2) = self.rects(c2);
            let overlap = e2.overlap + p2.intersect(&p1).area();
            if j == k || mostly_taken(overlap, c2.length as usize) {
                continue;
            }
            let px = distance_px(exit, c2.first()).min(distance_px(exit, c2.last()));
            if px * rate_b + c2.cost(self.budget_unit) > left {
                continue;
            }
            let local = if b2.intersect(&b1).is_empty() {
                self.local_gain(e2)
            } else {
                let own = (e2.own - removed(&p2)).max(0.0);
                let boxed = (e2.boxed - removed(&b2)).max(0.0);
                (1.0 - r) * own + r * boxed
            };
            let group = match (&st.pools, self.groups) {
                (Some(p), Some(g)) => p.gain_after(g.of(e1.idx), g.of(e2.idx)),
                _ => 0.0,
            };
            let g2 = local + group;
            let score = ratio(g1 + g2, e1.cost_t + px * rate_t + c2.cost(self.travel_unit));
            if best_score.is_none_or(|s| score > s) {
                best_score = Some(score);
            }
        }
        best_score.unwrap_or_else(|| ratio(g1, e1.cost_t))
    }

    /// Records the leg and updates position, spending, fields and taken pixels.
    fn commit(&self, st: &mut State, e: Eval, drive: Drive) {
        let cand = &self.cands[e.idx];
        let (own, boxed) = self.rects(cand);
        let mut gain = st.model.exact_gain(&own, &boxed, self.reduction);
        st.model.apply_model(&own, &boxed, self.reduction);
        if let (Some(p), Some(g)) = (st.pools.as_mut(), self.groups) {
            gain += p.gain(g.of(e.idx));
            p.apply(g.of(e.idx));
        }
        if let Some(f) = st.own_field.as_mut() {
            f.apply_own(&own);
        }
        st.taken.take(&own);
        st.dead[e.idx] = true;
        st.spent += drive.total(self.budget_unit);
        st.pos = cand.ends(e.reversed).1;
        st.legs.push(Leg {
            order: st.legs.len(),
            transect: cand.transect(),
            reversed: e.reversed,
            approach: drive.approach,
            gain,
            travel_m: drive.travel_m,
            travel_j: drive.travel_j,
            transect_m: drive.transect_m,
            transect_j: drive.transect_j,
        });
    }

    /// Why the first round chose nothing: no candidate reachable, or the cheapest needs more
    /// than the budget.
    fn nothing_fits(&self, st: &State, refused: Option<(f64, f64)>) -> SuggestError {
        let estimated = st
            .evals
            .iter()
            .map(|e| (e.travel_b, e.cost_b - e.travel_b))
            .filter(|&(t, c)| st.spent + t + c > self.budget);
        let cheapest = estimated
            .chain(refused)
            .min_by(|a, b| (a.0 + a.1).total_cmp(&(b.0 + b.1)));
        match cheapest {
            None => SuggestError::Unreachable {
                x: st.pos.0,
                y: st.pos.1,
            },
            Some((travel, transect)) => SuggestError::BudgetBelowNearest {
                budget: self.budget,
                unit: self.budget_unit,
                travel,
                transect,
            },
        }
    }

    /// The gain rule's gain of a costed candidate: the neighbourhood's and the groups'.
    #[inline]
    fn gain(&self, e: &Eval) -> f64 {
        self.local_gain(e) + e.group
    }

    /// The neighbourhood model's gain of a costed candidate.
    #[inline]
    fn local_gain(&self, e: &Eval) -> f64 {
        (1.0 - self.reduction) * e.own + self.reduction * e.boxed
    }

    /// A candidate's own pixels and its neighbourhood box.
    #[inline]
    fn rects(&self, c: &Candidate) -> (Rect, Rect) {
        let own = c.own();
        (own, own.grown(self.reach, self.width, self.height))
    }

    /// A drive's (travel, transect) in the budget's unit.
    fn parts(&self, d: &Drive) -> (f64, f64) {
        match self.budget_unit {
            Unit::Metres => (d.travel_m, d.transect_m),
            Unit::Joules => (d.travel_j, d.transect_j),
        }
    }
}

/// The index of the largest score; ties go to the first.
fn best(scores: impl Iterator<Item = (f64, usize)>) -> Option<usize> {
    let mut out: Option<(f64, usize)> = None;
    for (s, k) in scores {
        if out.is_none_or(|(b, _)| s > b) {
            out = Some((s, k));
        }
    }
    out.map(|(_, k)| k)
}

/// Gain per cost; a free leg with any gain beats every other.
#[inline]
fn ratio(gain: f64, cost: f64) -> f64 {
    if cost > 0.0 {
        gain / cost
    } else if gain > 0.0 {
        f64::INFINITY
    } else {
        0.0
    }
}

/// Straight-line distance between two pixels (px).
#[inline]
fn distance_px(a: (usize, usize), b: (usize, usize)) -> f64 {
    let dx = a.0 as f64 - b.0 as f64;
    let dy = a.1 as f64 - b.1 as f64;
    (dx * dx + dy * dy).sqrt()
}
