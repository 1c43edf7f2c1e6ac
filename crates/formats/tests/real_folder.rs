//! Tests on the real labelled imagery committed in `datasets/dubai-aerial` (CC0). Set
//! `ENERGYMAP_DUBAI_DIR` to use another copy.

use std::path::PathBuf;

use energymap_data::{RobotProfile, TransectConfig, TransectSet};
use energymap_formats::folder::{LabelledFolder, tiles};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn dubai() -> LabelledFolder {
    let dir = std::env::var_os("ENERGYMAP_DUBAI_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest_dir().join("../../datasets/dubai-aerial"));
    LabelledFolder::open(&dir).expect("the Dubai folder opens")
}

#[test]
fn the_folder_splits_by_tile() {
    let folder = dubai();
    assert_eq!(
        folder.groups(),
        ["tile1", "tile2", "tile3", "tile4", "tile5", "tile6"]
    );
    let held = folder.indices_in(&["tile5", "tile6"]);
    assert_eq!(held.len(), 18);
    assert!(
        held.iter()
            .all(|&i| folder.entries()[i].stem.starts_with("tile5_")
                || folder.entries()[i].stem.starts_with("tile6_"))
    );
    // tile5 images are 1126 x 1058: half-overlapping 256 px windows, at most 16, all inside.
    let crops = folder.tiled_scenes(held[0], 256, 128, 16).unwrap();
    assert_eq!(crops.len(), 16);
    assert!(crops.iter().all(|c| c.rgb.dimensions() == (256, 256)));
}

#[test]
fn classes_and_robots_from_the_real_table() {
    let folder = dubai();
    assert_eq!(folder.len(), 54);
    let t = folder.classes();
    assert_eq!(t.len(), 7);
    assert!(t.get(t.index_of("unannotated").unwrap()).unwrap().ignore);
    assert!(!t.get(t.index_of("water").unwrap()).unwrap().traversable);
    let husky = RobotProfile::resolve("husky", Some(t)).unwrap();
    assert_eq!(husky.costs["road"], 160.0);
    assert_eq!(husky.costs["land"], 170.0);
    assert_eq!(husky.costs["vegetation"], 240.0);
    assert_eq!(husky.untraversable_cost, 250.0);
    assert_eq!(
        husky.noise_std,
        RobotProfile::builtin("husky").unwrap().noise_std
    );
}

#[test]
fn rgb_and_palette_masks_decode_to_known_classes() {
    let folder = dubai();
    // tile1 masks are RGB PNGs, tile2 masks palette PNGs: both must map every pixel.
    for stem in ["tile1_part001", "tile2_part001"] {
        let i = folder
            .entries()
            .iter()
            .position(|e| e.stem == stem)
            .unwrap();
        let img = folder.load(i).unwrap();
        assert_eq!(
            img.rgb.dimensions(),
            (img.labels.width() as u32, img.labels.height() as u32)
        );
        let mut seen = [0usize; 7];
        for &l in img.labels.as_slice() {
            seen[l as usize] += 1;
        }
        assert!(
            seen.iter().filter(|&&n| n > 0).count() >= 3,
            "{stem}: {seen:?}"
        );
    }
}

#[test]
fn crops_tiles_and_transects_on_a_real_image() {
    let folder = dubai();
    let img = folder.load(0).unwrap();
    let (w, h) = (img.labels.width(), img.labels.height());
    let windows = tiles(w, h, 256, 32, &folder.entries()[0].image).unwrap();
    assert!(windows.iter().all(|t| t.x + 256 <= w && t.y + 256 <= h));
    assert!(windows.iter().any(|t| t.x + 256 == w) && windows.iter().any(|t| t.y + 256 == h));
    let crop = img.crop(windows[0]).unwrap();
    assert_eq!((crop.labels.width(), crop.labels.height()), (256, 256));
    let measurable = folder.classes().measurable_mask(&crop.labels);
    let set = TransectSet::sample(
        &measurable,
        &TransectConfig::default(),
        &mut ChaCha8Rng::seed_from_u64(1),
    );
    assert!(
        set.drives
            .iter()
            .flat_map(|d| d.pixels())
            .all(|(x, y)| *measurable.get(x, y))
    );
    let robot = RobotProfile::resolve("husky", Some(folder.classes())).unwrap();
    let energy = robot.energy_map(&crop.labels, folder.classes()).unwrap();
    assert!(
        energy
            .as_slice()
            .iter()
            .all(|v| v.is_nan() || (160.0..=250.0).contains(v))
    );
}

// The package's directory as cargo gives it at run time (a test binary built in one checkout
// and reused by a target folder shared with another must read this checkout's files), else
// where it was built.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}
