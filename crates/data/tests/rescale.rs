//! Putting a scene at another scale: the sides follow the factor, labels stay classes of the
//! scene (never a blend), and a factor that leaves no pixel is refused.

use energymap_data::{ClassInfo, ClassTable, Scene};

use energymap_grid::Grid;

fn striped(w: usize, h: usize) -> Scene {
    let classes = ClassTable::new(vec![
        ClassInfo::new("ground", [10, 200, 10], true),
        ClassInfo::new("wall", [200, 10, 10], false),
        ClassInfo::new("water", [10, 10, 200], false),
    ])
    .unwrap();
    let labels = Grid::from_fn(w, h, |x, _| (x / 3 % 3) as u8);
    let rgb = classes.colourise(&labels);
    Scene::from_labelled(rgb, labels, classes)
}

#[test]
fn sides_follow_the_factor_and_labels_stay_classes() {
    let scene = striped(30, 12);
    for (factor, (w, h)) in [(2.0, (60, 24)), (0.5, (15, 6)), (1.0 / 3.0, (10, 4))] {
        let s = scene.rescaled(factor).unwrap();
        assert_eq!((s.labels.width(), s.labels.height()), (w, h));
        assert_eq!((s.rgb.width() as usize, s.rgb.height() as usize), (w, h));
        assert!(s.labels.as_slice().iter().all(|&c| c < 3));
    }
    // Doubling repeats every label twice along a row: nearest neighbour, nothing blended.
    let doubled = scene.rescaled(2.0).unwrap();
    for x in 0..60 {
        assert_eq!(doubled.labels.get(x, 5), scene.labels.get(x / 2, 2));
    }
    assert_eq!(scene.rescaled(1.0).unwrap().labels, scene.labels);
}

#[test]
fn a_factor_that_leaves_nothing_is_refused() {
    let scene = striped(30, 12);
    for factor in [0.0, -1.0, f64::NAN, f64::INFINITY, 0.01] {
        assert!(scene.rescaled(factor).is_none(), "factor {factor}");
    }
    assert!(scene.resized(0, 5).is_none());
}
