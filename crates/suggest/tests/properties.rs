//! Properties every suggestion keeps, on random small maps and every rule: transects on
//! measurable ground inside the image, the budget kept, approaches that are drivable paths
//! joining the legs, and the same answer twice.

use energymap_grid::Grid;
use energymap_suggest::{Belief, Budget, Per, Rule, SuggestError, SuggestOptions, suggest};
use proptest::prelude::*;

/// A random scene: size, wall discs, error, measured runs, start, budget, options.
#[derive(Debug, Clone)]
struct Case {
    w: usize,
    h: usize,
    discs: Vec<(usize, usize, usize)>,
    seed: u64,
    measured_rows: Vec<(usize, usize, usize)>,
    start_pick: usize,
    budget: f64,
    joules: bool,
    rule: Rule,
    lengths: Vec<usize>,
    stride: usize,
    reach: usize,
    reduction: f32,
    count: usize,
}

fn rule() -> impl Strategy<Value = Rule> {
    prop_oneof![
        any::<u64>().prop_map(|seed| Rule::Random { seed }),
        Just(Rule::MaxUncertainty),
        (any::<bool>(), 0usize..4).prop_map(|(m, lookahead)| Rule::Gain {
            per: if m { Per::Metre } else { Per::Joule },
            lookahead,
        }),
    ]
}

fn case() -> impl Strategy<Value = Case> {
    (
        (12usize..40, 12usize..40),
        prop::collection::vec((0usize..40, 0usize..40, 1usize..6), 0..4),
        any::<u64>(),
        prop::collection::vec((0usize..40, 0usize..40, 1usize..12), 0..4),
        any::<usize>(),
        (0.2f64..40.0, any::<bool>()),
        rule(),
        prop::collection::vec(1usize..12, 1..3),
        (1usize..4, 0usize..6, 0.0f32..=1.0, 1usize..5),
    )
        .prop_map(
            |(
                (w, h),
                discs,
                seed,
                measured_rows,
                start_pick,
                (budget, joules),
                rule,
                lengths,
                o,
            )| {
                Case {
                    w,
                    h,
                    discs,
                    seed,
                    measured_rows,
                    start_pick,
                    budget,
                    joules,
                    rule,
                    lengths,
                    stride: o.0,
                    reach: o.1,
                    reduction: o.2,
                    count: o.3,
                }
            },
        )
}

/// A small deterministic hash for per-pixel values.
fn hash(seed: u64, x: usize, y: usize) -> u64 {
    let mut z = seed ^ ((x as u64) << 32 | y as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

struct Scene {
    energy: Grid<f32>,
    ok: Grid<bool>,
    error: Grid<f32>,
    measured: Grid<bool>,
    start: Option<(usize, usize)>,
}

fn scene(c: &Case) -> Scene {
    let wall = |x: usize, y: usize| {
        c.discs
            .iter()
            .any(|&(cx, cy, r)| x.abs_diff(cx).pow(2) + y.abs_diff(cy).pow(2) <= r * r)
    };
    let energy = Grid::from_fn(c.w, c.h, |x, y| {
        if wall(x, y) {
            f32::NAN
        } else {
            50.0 + (hash(c.seed, x, y) % 200) as f32
        }
    });
    // Mostly measurable where traversable; a few traversable pixels forbid transects.
    let ok = Grid::from_fn(c.w, c.h, |x, y| {
        energy.get(x, y).is_finite() && !hash(c.seed ^ 1, x, y).is_multiple_of(23)
    });
    let error = Grid::from_fn(c.w, c.h, |x, y| match hash(c.seed ^ 2, x, y) % 50 {
        0 => f32::NAN,
        1 => -1.0,
        v => v as f32 * 0.3,
    });
    let mut measured = Grid::filled(c.w, c.h, false);
    for &(x0, y, n) in &c.measured_rows {
        for x in x0..(x0 + n).min(c.w) {
            if y < c.h {
                measured.set(x, y, true);
            }
        }
    }
    let open: Vec<(usize, usize)> = energy
        .iter_xy()
        .filter(|(_, _, e)| e.is_finite())
        .map(|(x, y, _)| (x, y))
        .collect();
    let start = (!open.is_empty()).then(|| open[c.start_pick % open.len()]);
    Scene {
        energy,
        ok,
        error,
        measured,
        start,
    }
}

/// Whether a move between neighbours stays on traversable pixels without cutting a corner.
fn allowed(energy: &Grid<f32>, a: (usize, usize), b: (usize, usize)) -> bool {
    let open = |p: (usize, usize)| energy.get(p.0, p.1).is_finite();
    let (dx, dy) = (a.0.abs_diff(b.0), a.1.abs_diff(b.1));
    if dx.max(dy) != 1 || !open(b) {
        return false;
    }
    dx + dy == 1 || (open((a.0, b.1)) && open((b.0, a.1)))
}

fn check(c: &Case) -> Result<(), TestCaseError> {
    let sc = scene(c);
    let Some(start) = sc.start else {
        return Ok(());
    };
    let belief = Belief {
        energy: &sc.energy,
        transect_ok: &sc.ok,
        expected_error: &sc.error,
        gsd_m: 0.25,
        groups: None,
    };
    let budget = if c.joules {
        Budget::Joules(c.budget * 150.0)
    } else {
        Budget::Metres(c.budget)
    };
    let options = SuggestOptions {
        count: c.count,
        lengths: c.lengths.clone(),
        stride_px: c.stride,
        reach_px: c.reach,
        neighbour_reduction: c.reduction,
        rule: c.rule,
        ..SuggestOptions::default()
    };
    let out = suggest(&belief, &sc.measured, start, budget, &options);
    prop_assert_eq!(
        &out,
        &suggest(&belief, &sc.measured, start, budget, &options),
        "not deterministic"
    );
    let s = match out {
        Ok(s) => s,
        Err(
            SuggestError::NoCandidates { .. }
            | SuggestError::Unreachable { .. }
            | SuggestError::BudgetBelowNearest { .. },
        ) => return Ok(()),
        Err(e) => return Err(TestCaseError::fail(format!("unexpected error: {e}"))),
    };
    prop_assert!(!s.legs.is_empty() && s.legs.len() <= c.count);
    let mut pos = start;
    let mut total = 0.0;
    for (i, leg) in s.legs.iter().enumerate() {
        let t = leg.transect;
        prop_assert_eq!(leg.order, i);
        prop_assert!(t.fits(c.w, c.h), "{:?} leaves the image", t);
        prop_assert!(c.lengths.contains(&t.length));
        prop_assert!(t.x.is_multiple_of(c.stride) && t.y.is_multiple_of(c.stride));
        for (x, y) in t.pixels() {
            prop_assert!(*sc.ok.get(x, y) && sc.energy.get(x, y).is_finite());
        }
        let measured = t.pixels().filter(|&(x, y)| *sc.measured.get(x, y)).count();
        prop_assert!(measured * 10 <= t.length);
        let driven = leg.driven();
        let a = &leg.approach;
        prop_assert_eq!(
            a.first(),
            Some(&pos),
            "approach must leave from the position"
        );
        prop_assert_eq!(a.last(), driven.first(), "approach must end at the entry");
        for w in a.windows(2) {
            prop_assert!(allowed(&sc.energy, w[0], w[1]), "bad step {:?}", w);
        }
        prop_assert!((leg.transect_m - (t.length as f64 - 1.0) * 0.25).abs() < 1e-12);
        prop_assert!(leg.gain >= -1e-9 && leg.travel_m >= 0.0 && leg.travel_j >= 0.0);
        total += match budget {
            Budget::Metres(_) => leg.travel_m + leg.transect_m,
            Budget::Joules(_) => leg.travel_j + leg.transect_j,
        };
        pos = *driven.last().expect("a transect has pixels");
    }
    prop_assert!(
        total <= budget.amount() + 1e-9,
        "{} over {:?}",
        total,
        budget
    );
    let route = s.route();
    prop_assert_eq!(route.first(), Some(&start));
    for w in route.windows(2) {
        prop_assert!(allowed(&sc.energy, w[0], w[1]), "bad route step {:?}", w);
    }
    prop_assert!(s.expected_error_after <= s.expected_error_before + 1e-9);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn suggestions_keep_ground_budget_paths_and_determinism(c in case()) {
        check(&c)?;
    }
}
