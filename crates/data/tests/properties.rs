//! Property tests of transects and ground-truth interpolation.

use energymap_data::measure::{Measurement, Measurements};
use energymap_data::{
    ClassInfo, ClassTable, Orientation, TransectConfig, TransectSet, Unmeasured,
    interpolate_ground_truth,
};
use energymap_grid::Grid;
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A random measurable mask: blocks of obstacles on open ground.
fn mask_strategy() -> impl Strategy<Value = Grid<bool>> {
    (
        20usize..160,
        20usize..160,
        any::<u64>(),
        prop_oneof![Just(0.0), 0.0f64..0.6],
    )
        .prop_map(|(w, h, seed, p)| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let cell = 8;
            let blocked: Vec<bool> = (0..w.div_ceil(cell) * h.div_ceil(cell))
                .map(|_| rand::Rng::random_bool(&mut rng, p))
                .collect();
            Grid::from_fn(w, h, |x, y| {
                !blocked[(y / cell) * w.div_ceil(cell) + x / cell]
            })
        })
}

proptest! {
    // A fixed seed keeps CI reproducible; raise PROPTEST_CASES locally to explore more.
    #![proptest_config(ProptestConfig { rng_seed: RngSeed::Fixed(0xe4e7), ..ProptestConfig::with_cases(64) })]

    #[test]
    fn transects_follow_the_reference(mask in mask_strategy(), seed in any::<u64>()) {
        let cfg = TransectConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let set = TransectSet::sample(&mask, &cfg, &mut rng);
        prop_assert!(set.transects.len() <= 16);
        if mask.as_slice().iter().all(|&m| m) {
            // Open ground: every drawn transect is kept.
            prop_assert!(set.transects.len() >= 6, "{} transects", set.transects.len());
        }
        for t in &set.transects {
            let span = match t.orientation {
                Orientation::Horizontal => mask.width(),
                Orientation::Vertical => mask.height(),
            };
            prop_assert_eq!(t.length, t.length.clamp(60, 120).min(span));
            prop_assert!(*mask.get(t.x, t.y), "start on untraversable ground");
            let pixels: Vec<_> = t.pixels().collect();
            prop_assert_eq!(pixels.len(), t.length);
            for (i, &(x, y)) in pixels.iter().enumerate() {
                prop_assert!(x < mask.width() && y < mask.height());
                // One pixel wide: exactly one coordinate advances, by one per step.
                match t.orientation {
                    Orientation::Horizontal => prop_assert_eq!((x, y), (t.x + i, t.y)),
                    Orientation::Vertical => prop_assert_eq!((x, y), (t.x, t.y + i)),
                }
            }
        }
        for d in &set.drives {
            prop_assert!(d.pixels().all(|(x, y)| *mask.get(x, y)), "drive on untraversable pixel");
        }
        let planned: usize = set.transects.iter().map(|t| t.pixels().filter(|&(x, y)| *mask.get(x, y)).count()).sum();
        let driven: usize = set.drives.iter().map(|d| d.length).sum();
        prop_assert_eq!(planned, driven, "drives are exactly the traversable part");
        let again = TransectSet::sample(&mask, &cfg, &mut ChaCha8Rng::seed_from_u64(seed));
        prop_assert_eq!(again, set);
    }

    #[test]
    fn truth_is_e_over_l_and_scales_with_measurements(
        labels in prop::collection::vec(0u8..3, 64),
        values in prop::collection::vec((50.0f32..400.0, 0.1f32..3.0), 64),
        measured in prop::collection::vec(any::<bool>(), 64),
        k in 0.1f32..5.0,
    ) {
        let table = ClassTable::new(vec![
            ClassInfo::new("a", [1, 0, 0], true),
            ClassInfo::new("b", [2, 0, 0], true),
            ClassInfo::new("wall", [3, 0, 0], false),
        ]).unwrap();
        let labels = Grid::from_vec(8, 8, labels).unwrap();
        let points: Vec<Measurement> = (0..64)
            .filter(|&i| measured[i])
            .map(|i| Measurement { x: i % 8, y: i / 8, e: values[i].0, length_px: values[i].1 })
            .collect();
        let m = Measurements::new(8, 8, points.clone()).unwrap();
        let gt = interpolate_ground_truth(&labels, &table, &m, 250.0, 0.2, Unmeasured::Nan).unwrap();
        for class in 0..2u8 {
            let (e, l) = points.iter().filter(|p| *labels.get(p.x, p.y) == class)
                .fold((0.0f64, 0.0f64), |(e, l), p| (e + (p.e * p.length_px) as f64, l + p.length_px as f64));
            for (x, y, &lab) in labels.iter_xy() {
                if lab == class {
                    let v = *gt.map.get(x, y);
                    if l > 0.0 {
                        prop_assert!((v as f64 - e / l).abs() < 1e-3 * (e / l), "{v} vs {}", e / l);
                    } else {
                        prop_assert!(v.is_nan());
                    }
                }
            }
        }
        let scaled = interpolate_ground_truth(&labels, &table, &m.scaled(k), 250.0, 0.2, Unmeasured::Nan).unwrap();
        for (x, y, &lab) in labels.iter_xy() {
            let (a, b) = (*gt.map.get(x, y), *scaled.map.get(x, y));
            if lab == 2 {
                prop_assert_eq!(b, 250.0);
            } else if a.is_finite() {
                prop_assert!((b - k * a).abs() <= 1e-3 * k * a, "{b} vs {k} * {a}");
            }
        }
    }

}

#[test]
fn transect_orientations_and_counts_cover_their_ranges() {
    let mask = Grid::filled(256, 256, true);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut counts = std::collections::BTreeSet::new();
    let (mut horizontal, mut total) = (0, 0);
    let (mut min_len, mut max_len) = (usize::MAX, 0);
    for _ in 0..500 {
        let set = TransectSet::sample(&mask, &TransectConfig::default(), &mut rng);
        counts.insert(set.transects.len());
        for t in &set.transects {
            total += 1;
            horizontal += usize::from(t.orientation == Orientation::Horizontal);
            min_len = min_len.min(t.length);
            max_len = max_len.max(t.length);
        }
    }
    assert_eq!(counts, (6..=16).collect());
    assert_eq!((min_len, max_len), (60, 120));
    let share = horizontal as f64 / total as f64;
    assert!((0.45..0.55).contains(&share), "horizontal share {share}");
}
