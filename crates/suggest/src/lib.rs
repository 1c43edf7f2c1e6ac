//! Which transects a ground robot should drive next.
//!
//! The robot learns its unit-distance energy e (J/m) by driving transects: straight,
//! one-pixel-wide runs on traversable ground. Driving costs metres and joules, so where to
//! measure next is a trade between how much a transect would improve the predicted energy map
//! and what reaching and driving it costs. This crate proposes the next K transects and the
//! route that drives them: greedily, each the best expected-error reduction (over the transect
//! and its neighbourhood, with diminishing returns) per metre or joule of travel and transect,
//! within a budget ([`Rule::Gain`]). The same code path serves the simpler rules a study
//! compares it with: the reference's random draw ([`Rule::Random`]) and the largest error on
//! the transect itself ([`Rule::MaxUncertainty`]). Travel is planned on the planner's graph
//! (`energymap-planner`), so the route's metres and joules are what the robot would drive.

mod candidates;
mod error;
mod field;
mod groups;
mod select;
mod travel;
mod types;

pub use error::SuggestError;
pub use groups::{colour_groups, kmeans_groups};
pub use types::{Belief, Budget, Leg, Per, Rule, SuggestOptions, Suggestion, Unit};

use energymap_grid::Grid;

use crate::field::{ErrorField, Taken};
use crate::groups::{GroupCounts, Pools};
use crate::select::Planner;
use crate::travel::Travel;

/// Proposes up to `options.count` transects and the route that drives them from `start`, within
/// `budget` (travel and transects, no return), avoiding pixels already `measured`.
///
/// Each round costs every candidate from the robot's position (one planner cost field), lets
/// the rule choose among those the budget still allows, drives to the chosen one's nearer end
/// and updates the expected error. Fewer legs come back when nothing more fits the budget; a
/// candidate without gain is still eligible, so the rules are compared on equal counts. The
/// same inputs give the same answer: ties go to the candidate first in order (starts row by
/// row, horizontal before vertical, shorter before longer).
///
/// Errors name the input at fault: grid sizes, gsd, budget, options, a start outside the map
/// or in a wall, no candidate at all, none reachable, or a budget below the nearest transect.
///
/// ```
/// use energymap_grid::Grid;
/// use energymap_suggest::{Belief, Budget, Per, Rule, SuggestOptions, suggest};
/// use energymap_data::Orientation;
///
/// // Flat 100 J/m ground, 0.1 m/px; the map is uncertain along row 20 only.
/// let energy = Grid::filled(40, 40, 100.0_f32);
/// let ok = Grid::filled(40, 40, true);
/// let error = Grid::from_fn(40, 40, |_, y| if y == 20 { 30.0_f32 } else { 1.0 });
/// let belief = Belief {
///     energy: &energy,
///     transect_ok: &ok,
///     expected_error: &error,
///     gsd_m: 0.1,
///     groups: None,
/// };
/// let options = SuggestOptions {
///     count: 1,
///     lengths: vec![10],
///     stride_px: 2,
///     reach_px: 2,
///     rule: Rule::Gain { per: Per::Metre, lookahead: 0 },
///     ..SuggestOptions::default()
/// };
/// let measured = Grid::filled(40, 40, false);
/// let s = suggest(&belief, &measured, (0, 0), Budget::Metres(20.0), &options).unwrap();
/// let t = s.legs[0].transect;
/// assert_eq!((t.y, t.orientation), (20, Orientation::Horizontal));
/// assert!(s.metres <= 20.0);
/// assert!(s.expected_error_after < s.expected_error_before);
/// ```
pub fn suggest(
    belief: &Belief,
    measured: &Grid<bool>,
    start: (usize, usize),
    budget: Budget,
    options: &SuggestOptions,
) -> Result<Suggestion, SuggestError> {
    validate(belief, measured, start, budget, options)?;
    let budget_unit = budget.unit();
    let travel_unit = match options.rule {
        Rule::Gain { per, .. } => per.unit(),
        Rule::Random { .. } | Rule::MaxUncertainty => budget_unit,
    };
    let metres = travel_unit == Unit::Metres || budget_unit == Unit::Metres;
    let travel = Travel::new(belief.energy, belief.gsd_m, metres)?;
    let mut lengths = options.lengths.clone();
    lengths.sort_unstable();
    lengths.dedup();
    let taken = Taken::new(measured);
    let cands = candidates::enumerate(
        belief.energy,
        belief.transect_ok,
        &taken,
        &lengths,
        options.stride_px,
        belief.gsd_m,
    );
    if cands.is_empty() {
        return Err(SuggestError::NoCandidates {
            shortest: lengths[0],
            stride: options.stride_px,
        });
    }
    let reduction = f64::from(options.neighbour_reduction);
    // With groups, a share of each pixel's expected error goes with its group, the rest
    // stays for the neighbourhood model.
    let share = belief
        .groups
        .map_or(0.0, |_| f64::from(options.group_share));
    let local = belief
        .expected_error
        .map(|&e| (f64::from(e) * (1.0 - share)) as f32);
    let model = ErrorField::new(&local, measured, options.reach_px, reduction);
    let groups = belief.groups.map(|g| {
        let u: Vec<f64> = belief
            .expected_error
            .as_slice()
            .iter()
            .zip(measured.as_slice())
            .map(|(&e, &m)| {
                if m || !(e.is_finite() && e > 0.0) {
                    0.0
                } else {
                    f64::from(e)
                }
            })
            .collect();
        let scale = f64::from(options.group_scale_px);
        (
            GroupCounts::new(&cands, g),
            Pools::new(&u, g, measured, share, scale),
        )
    });
    let (counts, pools) = groups.unzip();
    let planner = Planner {
        rule: options.rule,
        count: options.count,
        travel,
        cands,
        width: belief.energy.width(),
        height: belief.energy.height(),
        budget: budget.amount(),
        budget_unit,
        travel_unit,
        reach: options.reach_px,
        reduction,
        groups: counts.as_ref(),
    };
    planner.run(start, model, pools, taken)
}

/// Checks sizes, scalars, options and the start before any work.
fn validate(
    belief: &Belief,
    measured: &Grid<bool>,
    start: (usize, usize),
    budget: Budget,
    options: &SuggestOptions,
) -> Result<(), SuggestError> {
    let (w, h) = (belief.energy.width(), belief.energy.height());
    let sizes = [
        (
            "transect_ok",
            belief.transect_ok.width(),
            belief.transect_ok.height(),
        ),
        (
            "expected_error",
            belief.expected_error.width(),
            belief.expected_error.height(),
        ),
        ("measured", measured.width(), measured.height()),
    ];
    let groups = belief.groups.map(|g| ("groups", g.width(), g.height()));
    let sizes = sizes.into_iter().chain(groups);
    for (grid, width, height) in sizes {
        if (width, height) != (w, h) {
            return Err(SuggestError::SizeMismatch {
                grid,
                width,
                height,
                expected_width: w,
                expected_height: h,
            });
        }
    }
    if !(belief.gsd_m.is_finite() && belief.gsd_m > 0.0) {
        return Err(SuggestError::InvalidGsd(belief.gsd_m));
    }
    let amount = budget.amount();
    if !(amount.is_finite() && amount > 0.0) {
        return Err(SuggestError::InvalidBudget {
            value: amount,
            unit: budget.unit(),
        });
    }
    check_options(options)?;
    if start.0 >= w || start.1 >= h {
        return Err(SuggestError::StartOutside {
            x: start.0,
            y: start.1,
            width: w,
            height: h,
        });
    }
    if !belief.energy.get(start.0, start.1).is_finite() {
        return Err(SuggestError::StartUntraversable {
            x: start.0,
            y: start.1,
        });
    }
    Ok(())
}

/// Checks the options' counts and shares.
fn check_options(options: &SuggestOptions) -> Result<(), SuggestError> {
    if options.count == 0 {
        return Err(SuggestError::ZeroCount);
    }
    if options.lengths.is_empty() {
        return Err(SuggestError::NoLengths);
    }
    if options.lengths.contains(&0) {
        return Err(SuggestError::ZeroLength);
    }
    if options.stride_px == 0 {
        return Err(SuggestError::ZeroStride);
    }
    let r = options.neighbour_reduction;
    if !(0.0..=1.0).contains(&r) {
        return Err(SuggestError::InvalidReduction(r));
    }
    if !(0.0..=1.0).contains(&options.group_share) {
        return Err(SuggestError::InvalidGroupShare(options.group_share));
    }
    if !(options.group_scale_px.is_finite() && options.group_scale_px > 0.0) {
        return Err(SuggestError::InvalidGroupScale(options.group_scale_px));
    }
    Ok(())
}
