//! The real labelled imagery (`datasets/dubai-aerial`, CC0), split by whole tiles: tiles 1 to
//! 4 join the pretraining beside the synthetic cornfield; tiles 5 and 6 are the real site held
//! out from it, 4 of whose images are fine-tuned on and the other 14 tested on. No crop of one
//! image, and no image of one tile, lies on both sides of a split.

use std::path::{Path, PathBuf};

use anyhow::Result;
use energymap_data::RobotProfile;
use energymap_data::SampleConfig;
use energymap_formats::LabelledFolder;
use energymap_model::{Augment, CostRandomisation, SceneSource};
use serde_json::json;

/// The tiles whose images the networks pretrain on.
pub const PRETRAIN_TILES: [&str; 4] = ["tile1", "tile2", "tile3", "tile4"];
/// The tiles held out as the real test site.
pub const HELD_OUT_TILES: [&str; 2] = ["tile5", "tile6"];
/// Images of each held-out tile fine-tuned on (the first by name): 4 in all.
pub const ADAPT_PER_TILE: usize = 2;

/// The opened folder of real imagery.
#[derive(Debug, Clone)]
pub struct RealImagery {
    pub dir: PathBuf,
    pub folder: LabelledFolder,
}

impl RealImagery {
    /// The folder at `dir`; `None` when it is absent (`ENERGYMAP_DUBAI_DIR` naming a missing
    /// copy), so the study runs on synthetic scenes alone and says so.
    pub fn open(dir: &Path) -> Result<Option<Self>> {
        if !dir.join("classes.toml").is_file() {
            return Ok(None);
        }
        Ok(Some(Self {
            dir: dir.to_path_buf(),
            folder: LabelledFolder::open(dir)?,
        }))
    }

    /// The pretraining's images: those of [`PRETRAIN_TILES`].
    pub fn pretraining_images(&self) -> Vec<usize> {
        self.folder.indices_in(&PRETRAIN_TILES)
    }

    /// The held-out site: (images fine-tuned on, images tested on).
    pub fn held_out(&self) -> (Vec<usize>, Vec<usize>) {
        let mut adapt = Vec::new();
        let mut test = Vec::new();
        for tile in HELD_OUT_TILES {
            let images = self.folder.indices_in(&[tile]);
            let k = ADAPT_PER_TILE.min(images.len());
            adapt.extend_from_slice(&images[..k]);
            test.extend_from_slice(&images[k..]);
        }
        (adapt, test)
    }

    /// The pretraining's real part: random crops of the whole images of [`PRETRAIN_TILES`],
    /// measured by the Rover of `classes.toml` with its costs randomised per draw as for the
    /// synthetic scenes (so the network reads costs from the measurements on real imagery
    /// too), varied as other flights and cameras vary ([`Augment::real_imagery`]).
    pub fn pretraining_source(&self, size: usize) -> Result<SceneSource> {
        let scenes = self
            .pretraining_images()
            .into_iter()
            .map(|i| self.folder.scene(i))
            .collect::<energymap_formats::Result<Vec<_>>>()?;
        Ok(SceneSource {
            scenes,
            robot: RobotProfile::resolve("rover", Some(self.folder.classes()))?,
            costs: CostRandomisation::default(),
            sample: SampleConfig {
                size,
                ..SampleConfig::default()
            },
            augment: Augment::real_imagery(),
        })
    }

    /// What a training's stage records of its real part: retrained when any of it changes.
    pub fn pretraining_inputs(&self, share: f64) -> serde_json::Value {
        let stems: Vec<&str> = self
            .pretraining_images()
            .into_iter()
            .map(|i| self.folder.entries()[i].stem.as_str())
            .collect();
        json!({
            "dir": self.dir.display().to_string(),
            "images": stems,
            "share": share,
            "robot": "rover",
            "costs": CostRandomisation::default(),
            "augment": Augment::real_imagery(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_split_is_by_whole_tiles() {
        let dir = crate::workspace_root().join("datasets/dubai-aerial");
        let real = RealImagery::open(&dir)
            .unwrap()
            .expect("the committed real imagery");
        let tile = |i: usize| real.folder.entries()[i].group().to_string();
        let pretraining = real.pretraining_images();
        let (adapt, test) = real.held_out();
        assert_eq!((pretraining.len(), adapt.len(), test.len()), (36, 4, 14));
        assert!(
            pretraining
                .iter()
                .all(|&i| PRETRAIN_TILES.contains(&tile(i).as_str()))
        );
        for &i in adapt.iter().chain(&test) {
            assert!(HELD_OUT_TILES.contains(&tile(i).as_str()));
            assert!(!pretraining.contains(&i));
        }
        assert!(adapt.iter().all(|i| !test.contains(i)));
        for t in HELD_OUT_TILES {
            assert_eq!(
                adapt.iter().filter(|&&i| tile(i) == t).count(),
                ADAPT_PER_TILE
            );
        }
        // What a training's stage records names every pretraining image.
        let inputs = real.pretraining_inputs(0.5);
        assert_eq!(inputs["images"].as_array().map(Vec::len), Some(36));
        assert!(RealImagery::open(&dir.join("missing")).unwrap().is_none());
    }
}
