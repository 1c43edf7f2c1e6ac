//! What each rule chooses on small constructed maps, and each refusal's error.

use energymap_data::{Orientation, Transect};
use energymap_grid::Grid;
use energymap_suggest::{
    Belief, Budget, Per, Rule, SuggestError, SuggestOptions, Suggestion, Unit, suggest,
};

const N: usize = 64;
const GSD: f64 = 0.1;

/// Flat 100 J/m ground, transects allowed everywhere.
struct Scene {
    energy: Grid<f32>,
    ok: Grid<bool>,
    error: Grid<f32>,
    measured: Grid<bool>,
}

impl Scene {
    fn new(error: impl FnMut(usize, usize) -> f32) -> Self {
        Self {
            energy: Grid::filled(N, N, 100.0),
            ok: Grid::filled(N, N, true),
            error: Grid::from_fn(N, N, error),
            measured: Grid::filled(N, N, false),
        }
    }

    fn belief(&self) -> Belief<'_> {
        Belief {
            energy: &self.energy,
            transect_ok: &self.ok,
            expected_error: &self.error,
            gsd_m: GSD,
            groups: None,
        }
    }

    fn run(
        &self,
        start: (usize, usize),
        budget: Budget,
        options: &SuggestOptions,
    ) -> Result<Suggestion, SuggestError> {
        suggest(&self.belief(), &self.measured, start, budget, options)
    }
}

fn options(count: usize, rule: Rule) -> SuggestOptions {
    SuggestOptions {
        count,
        lengths: vec![8, 12],
        stride_px: 2,
        reach_px: 4,
        neighbour_reduction: 0.5,
        rule,
        ..SuggestOptions::default()
    }
}

const GAIN: Rule = Rule::Gain {
    per: Per::Metre,
    lookahead: 0,
};

/// Pixels of a transect.
fn cells(t: &Transect) -> Vec<(usize, usize)> {
    t.pixels().collect()
}

/// Smallest Chebyshev distance between the pixels of two transects.
fn gap(a: &Transect, b: &Transect) -> usize {
    let mut d = usize::MAX;
    for p in cells(a) {
        for q in cells(b) {
            d = d.min(p.0.abs_diff(q.0).max(p.1.abs_diff(q.1)));
        }
    }
    d
}

#[test]
fn gain_picks_the_transect_through_a_high_error_stripe() {
    // Error 1 everywhere, 100 along row 30: the best transect lies on the stripe, and the
    // longest one there (its cost grows by less than its gain).
    let scene = Scene::new(|_, y| if y == 30 { 100.0 } else { 1.0 });
    let s = scene
        .run((10, 10), Budget::Metres(50.0), &options(1, GAIN))
        .expect("a suggestion");
    let t = s.legs[0].transect;
    assert_eq!(
        (t.y, t.orientation, t.length),
        (30, Orientation::Horizontal, 12)
    );
    assert!(s.expected_error_after < s.expected_error_before);
    assert!((s.expected_error_before - s.expected_error_after - s.legs[0].gain).abs() < 1e-6);
}

#[test]
fn per_metre_prefers_a_near_transect_over_a_slightly_better_far_one() {
    // Two short hot runs, nothing else: near (row 6) worth 10/px, far (row 56) worth 12/px.
    let scene = Scene::new(|x, y| match (x, y) {
        (0..12, 6) => 10.0,
        (40..52, 56) => 12.0,
        _ => 0.0,
    });
    let mut o = options(1, GAIN);
    o.lengths = vec![12];
    let s = scene
        .run((2, 2), Budget::Metres(50.0), &o)
        .expect("a suggestion");
    assert_eq!(s.legs[0].transect.y, 6, "{:?}", s.legs[0].transect);
    // By gain alone the far one wins: the max-uncertainty rule (no travel) takes it.
    o.rule = Rule::MaxUncertainty;
    let s = scene
        .run((2, 2), Budget::Metres(50.0), &o)
        .expect("a suggestion");
    assert_eq!(s.legs[0].transect.y, 56, "{:?}", s.legs[0].transect);
}

#[test]
fn diminishing_returns_send_the_second_pick_away_from_the_first() {
    // Two hot patches, 12 x 10 px, 12 px apart, nothing else. Without a neighbourhood
    // (reduction 0) a transect removes only its own pixels, so the second pick lies right
    // beside the first (the cheapest drive to a full 10/px); with one, the first's box covers
    // most of its patch at a tenth of its worth, and the second goes to the other patch.
    let scene = Scene::new(|x, y| match (x, y) {
        (26..38, 16..26) | (26..38, 38..48) => 10.0,
        _ => 0.0,
    });
    let mut o = options(2, GAIN);
    o.lengths = vec![12];
    o.reach_px = 4;
    o.neighbour_reduction = 0.0;
    let plain = scene
        .run((20, 10), Budget::Metres(50.0), &o)
        .expect("a suggestion");
    o.neighbour_reduction = 0.9;
    let damped = scene
        .run((20, 10), Budget::Metres(50.0), &o)
        .expect("a suggestion");
    let [a, b] = [&plain.legs[0].transect, &plain.legs[1].transect];
    let [c, d] = [&damped.legs[0].transect, &damped.legs[1].transect];
    assert!(gap(a, b) <= 2, "plain: {a:?} then {b:?}");
    assert!(gap(c, d) > o.reach_px, "damped: {c:?} then {d:?}");
    let in_second = |t: &Transect| cells(t).iter().filter(|p| p.1 >= 38).count();
    assert!(
        in_second(c) == 0 && in_second(d) >= 6,
        "damped: {c:?} then {d:?}"
    );
}

#[test]
fn max_uncertainty_and_gain_differ_on_a_thin_line_beside_a_broad_patch() {
    // A thin hot line (own sum large, nothing around) left of the start, a broad warm patch
    // (own sum smaller, neighbourhood large) right of it, at the same distance.
    let scene = Scene::new(|x, y| match (x, y) {
        (8..20, 32) => 10.0,
        (44..60, 24..40) => 4.0,
        _ => 0.0,
    });
    let mut o = options(1, GAIN);
    o.lengths = vec![12];
    let start = (32, 32);
    let gain = scene
        .run(start, Budget::Metres(50.0), &o)
        .expect("a suggestion");
    o.rule = Rule::MaxUncertainty;
    let max_u = scene
        .run(start, Budget::Metres(50.0), &o)
        .expect("a suggestion");
    let (g, m) = (gain.legs[0].transect, max_u.legs[0].transect);
    assert!(g.x >= 40, "gain takes the patch: {g:?}");
    assert_eq!((m.x, m.y, m.orientation), (8, 32, Orientation::Horizontal));
    // By the neighbourhood model the gain rule's pick removes more expected error.
    assert!(gain.legs[0].gain > max_u.legs[0].gain);
}

#[test]
fn look_ahead_gives_up_the_best_first_pick_for_a_better_pair() {
    // Row 32: A (x 20..32, 10/px) and B (x 33..45, 9/px) on either side of the start, and C
    // (x 45..57, 10/px) right after B. Greedy takes A, then has to drive back across for B;
    // with look-ahead it takes B first, then C from B's exit.
    let scene = Scene::new(|x, y| match (x, y) {
        (20..=31, 32) | (45..=56, 32) => 10.0,
        (33..=44, 32) => 9.0,
        _ => 0.0,
    });
    let mut o = options(2, GAIN);
    o.lengths = vec![12];
    o.stride_px = 1;
    o.reach_px = 0;
    let start = (32, 33);
    let greedy = scene
        .run(start, Budget::Metres(50.0), &o)
        .expect("a suggestion");
    o.rule = Rule::Gain {
        per: Per::Metre,
        lookahead: 8,
    };
    let ahead = scene
        .run(start, Budget::Metres(50.0), &o)
        .expect("a suggestion");
    let xs = |s: &Suggestion| s.legs.iter().map(|l| l.transect.x).collect::<Vec<_>>();
    assert_eq!(xs(&greedy), [20, 33]);
    // C entered at B's exit (sharing that one pixel: under 10 %) or the pixel after it.
    assert!(
        xs(&ahead)[0] == 33 && (44..=45).contains(&xs(&ahead)[1]),
        "{:?}",
        xs(&ahead)
    );
    let gain = |s: &Suggestion| s.expected_error_before - s.expected_error_after;
    assert!(gain(&ahead) / ahead.metres > 1.3 * gain(&greedy) / greedy.metres);
}

#[test]
fn look_ahead_matches_greedy_for_a_single_leg() {
    let scene = Scene::new(|x, y| ((x * 13 + y * 7) % 17) as f32);
    let greedy = options(1, GAIN);
    let mut ahead = greedy.clone();
    ahead.rule = Rule::Gain {
        per: Per::Metre,
        lookahead: 4,
    };
    let a = scene
        .run((5, 5), Budget::Metres(8.0), &greedy)
        .expect("a suggestion");
    let b = scene
        .run((5, 5), Budget::Metres(8.0), &ahead)
        .expect("a suggestion");
    assert_eq!(a, b);
}

#[test]
fn route_joins_approaches_and_transects_without_repeated_cells() {
    let scene = Scene::new(|x, _| x as f32);
    let s = scene
        .run((0, 0), Budget::Joules(2_000.0), &options(3, GAIN))
        .expect("a suggestion");
    let route = s.route();
    assert_eq!(route[0], (0, 0));
    assert!(route.windows(2).all(|w| w[0] != w[1]));
    assert!(
        route
            .windows(2)
            .all(|w| w[0].0.abs_diff(w[1].0) <= 1 && w[0].1.abs_diff(w[1].1) <= 1)
    );
    assert!(s.joules <= 2_000.0);
    assert_eq!(s.transects().len(), s.legs.len());
}

#[test]
fn start_in_a_wall_is_refused() {
    let mut scene = Scene::new(|_, _| 1.0);
    scene.energy.set(3, 3, f32::NAN);
    let e = scene
        .run((3, 3), Budget::Metres(10.0), &options(1, GAIN))
        .unwrap_err();
    assert_eq!(e, SuggestError::StartUntraversable { x: 3, y: 3 });
    assert!(e.to_string().contains("wall"), "{e}");
}

#[test]
fn start_outside_is_refused() {
    let scene = Scene::new(|_, _| 1.0);
    let e = scene
        .run((N, 0), Budget::Metres(10.0), &options(1, GAIN))
        .unwrap_err();
    assert!(matches!(e, SuggestError::StartOutside { .. }), "{e}");
}

#[test]
fn budget_below_the_nearest_transect_is_refused_with_what_it_needs() {
    let scene = Scene::new(|_, _| 1.0);
    // The shortest candidate (8 px) needs 0.7 m to drive, from a start on it.
    let e = scene
        .run((0, 0), Budget::Metres(0.5), &options(1, GAIN))
        .unwrap_err();
    match e {
        SuggestError::BudgetBelowNearest {
            budget,
            unit,
            travel,
            transect,
        } => {
            assert_eq!((budget, unit), (0.5, Unit::Metres));
            assert!(
                (travel + transect - 0.7).abs() < 1e-9,
                "{travel} + {transect}"
            );
        }
        other => panic!("{other}"),
    }
    let msg = scene
        .run((0, 0), Budget::Metres(0.5), &options(1, GAIN))
        .unwrap_err()
        .to_string();
    assert_eq!(
        msg,
        "budget 0.5 m is below the nearest transect: 0.7 m to reach and drive it"
    );
}

#[test]
fn every_rule_refuses_a_budget_below_the_nearest_transect() {
    let scene = Scene::new(|_, _| 1.0);
    for rule in [Rule::Random { seed: 1 }, Rule::MaxUncertainty, GAIN] {
        let e = scene
            .run((1, 1), Budget::Joules(5.0), &options(2, rule))
            .unwrap_err();
        assert!(matches!(e, SuggestError::BudgetBelowNearest { .. }), "{e}");
    }
}

#[test]
fn mismatched_sizes_are_refused() {
    let mut scene = Scene::new(|_, _| 1.0);
    scene.error = Grid::filled(N, N - 1, 1.0);
    let e = scene
        .run((0, 0), Budget::Metres(10.0), &options(1, GAIN))
        .unwrap_err();
    assert_eq!(
        e,
        SuggestError::SizeMismatch {
            grid: "expected_error",
            width: N,
            height: N - 1,
            expected_width: N,
            expected_height: N,
        }
    );
}

#[test]
fn no_candidate_on_measurable_ground_is_refused() {
    let mut scene = Scene::new(|_, _| 1.0);
    scene.ok = Grid::filled(N, N, false);
    let e = scene
        .run((0, 0), Budget::Metres(10.0), &options(1, GAIN))
        .unwrap_err();
    assert!(matches!(e, SuggestError::NoCandidates { .. }), "{e}");
    // Nor where everything is measured already.
    let mut scene = Scene::new(|_, _| 1.0);
    scene.measured = Grid::filled(N, N, true);
    let e = scene
        .run((0, 0), Budget::Metres(10.0), &options(1, GAIN))
        .unwrap_err();
    assert!(matches!(e, SuggestError::NoCandidates { .. }), "{e}");
}

#[test]
fn a_start_walled_in_reaches_no_candidate() {
    let mut scene = Scene::new(|_, _| 1.0);
    for (x, y) in [(0, 1), (1, 1), (1, 0)] {
        scene.energy.set(x, y, f32::NAN);
    }
    let e = scene
        .run((0, 0), Budget::Metres(10.0), &options(1, GAIN))
        .unwrap_err();
    assert_eq!(e, SuggestError::Unreachable { x: 0, y: 0 });
}

#[test]
fn bad_scalars_and_options_are_refused() {
    let scene = Scene::new(|_, _| 1.0);
    let o = options(1, GAIN);
    let mut b = scene.belief();
    b.gsd_m = 0.0;
    let e = suggest(&b, &scene.measured, (0, 0), Budget::Metres(1.0), &o).unwrap_err();
    assert_eq!(e, SuggestError::InvalidGsd(0.0));
    let e = scene.run((0, 0), Budget::Metres(f64::NAN), &o).unwrap_err();
    assert!(matches!(e, SuggestError::InvalidBudget { .. }), "{e}");
    let e = scene.run((0, 0), Budget::Joules(-1.0), &o).unwrap_err();
    assert!(matches!(e, SuggestError::InvalidBudget { .. }), "{e}");
    let e = scene
        .run((0, 0), Budget::Metres(1.0), &options(0, GAIN))
        .unwrap_err();
    assert_eq!(e, SuggestError::ZeroCount);
    let mut bad = o.clone();
    bad.lengths = vec![8, 0];
    assert_eq!(
        scene.run((0, 0), Budget::Metres(1.0), &bad).unwrap_err(),
        SuggestError::ZeroLength
    );
    let mut bad = o.clone();
    bad.stride_px = 0;
    assert_eq!(
        scene.run((0, 0), Budget::Metres(1.0), &bad).unwrap_err(),
        SuggestError::ZeroStride
    );
    let mut bad = o;
    bad.neighbour_reduction = 1.5;
    assert_eq!(
        scene.run((0, 0), Budget::Metres(1.0), &bad).unwrap_err(),
        SuggestError::InvalidReduction(1.5)
    );
}

#[test]
fn negative_energy_is_a_planner_error() {
    let mut scene = Scene::new(|_, _| 1.0);
    scene.energy.set(9, 9, -5.0);
    let e = scene
        .run((0, 0), Budget::Metres(10.0), &options(1, GAIN))
        .unwrap_err();
    assert!(matches!(e, SuggestError::Planner(_)), "{e}");
}

#[test]
fn random_is_seeded() {
    let scene = Scene::new(|_, _| 1.0);
    let run = |seed| {
        scene
            .run(
                (0, 0),
                Budget::Metres(30.0),
                &options(3, Rule::Random { seed }),
            )
            .expect("a suggestion")
            .transects()
    };
    assert_eq!(run(3), run(3));
    assert_ne!(run(3), run(4));
}

/// Groups carry a class-level share: with one class measured already (far from the robot),
/// the next transect goes to the class nobody measured; without groups the two sides tie and
/// the first candidate in order (the measured class's side) wins.
#[test]
fn groups_send_the_next_transect_to_the_unmeasured_class() {
    let (w, h) = (60, 20);
    let energy = Grid::filled(w, h, 100.0f32);
    let ok = Grid::filled(w, h, true);
    let error = Grid::filled(w, h, 10.0f32);
    let groups = Grid::from_fn(w, h, |x, _| u16::from(x >= 30));
    let measured = Grid::from_fn(w, h, |x, y| y == 0 && x < 10);
    let run = |groups: Option<&Grid<u16>>| {
        let belief = Belief {
            energy: &energy,
            transect_ok: &ok,
            expected_error: &error,
            gsd_m: GSD,
            groups,
        };
        let options = SuggestOptions {
            count: 1,
            lengths: vec![8],
            stride_px: 2,
            reach_px: 2,
            rule: GAIN,
            group_share: 0.9,
            group_scale_px: 8.0,
            ..SuggestOptions::default()
        };
        suggest(
            &belief,
            &measured,
            (29, 10),
            Budget::Metres(100.0),
            &options,
        )
        .unwrap()
    };
    let with = run(Some(&groups));
    let x = with.legs[0].transect.x;
    assert!(x >= 30, "the unmeasured class: x = {x}");
    let without = run(None);
    assert!(
        without.legs[0].transect.x < 30,
        "{:?}",
        without.legs[0].transect
    );
    assert!(with.expected_error_after < with.expected_error_before);
}
