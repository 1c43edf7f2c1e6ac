//! The networks the study trains, each cached in a folder of its own under the output
//! (`models/<name>/`), so that experiments share them and a rerun loads instead of retraining.

use std::path::{Path, PathBuf};

use energymap_model::WEIGHTS_FILE;

/// A network of the study, by what it is trained for.
///
/// ```
/// use std::path::Path;
/// use energymap_study::{EXPERIMENTS, Model};
/// let out = Path::new("experiments/results/quick");
/// assert_eq!(
///     Model::Early.checkpoint(out),
///     Path::new("experiments/results/quick/models/early/model.bpk")
/// );
/// // Every experiment names the networks it reads, so retraining one reruns just those.
/// let fusion = EXPERIMENTS.iter().find(|e| e.name == "fusion_ablation").unwrap();
/// assert!(fusion.models.contains(&Model::Late));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Model {
    /// The early-fusion network pretrained on the cornfield and the real pretraining tiles.
    Early,
    /// The same with late fusion (`fusion_ablation`).
    Late,
    /// The reference's direct head (`head_ablation`).
    Direct,
    /// The pooled head (`head_ablation`, when the profile's head is another).
    Pooled,
    /// The pooled head on each pixel's most likely segment (`head_ablation`).
    PooledHard,
    /// [`Model::Early`] fine-tuned on the 4 garden images for the Husky.
    Finetuned,
    /// [`Model::Early`] fine-tuned on the real held-out site.
    Dubai,
    /// Early fusion on the ImageNet-pretrained encoder, after its first (frozen) phase.
    LiteEarly,
    /// [`Model::LiteEarly`] after its second phase, every weight learning.
    LiteEarlyUnfrozen,
    /// Late fusion on the pretrained encoder, first phase.
    LiteLate,
    /// [`Model::LiteLate`] after its second phase.
    LiteLateUnfrozen,
    /// [`Model::LiteEarlyUnfrozen`] fine-tuned on the garden.
    FinetunedLite,
    /// [`Model::LiteEarlyUnfrozen`] fine-tuned on the real held-out site.
    DubaiLite,
}

impl Model {
    /// Every network the study trains.
    pub const ALL: [Model; 13] = [
        Model::Early,
        Model::Late,
        Model::Direct,
        Model::Pooled,
        Model::PooledHard,
        Model::Finetuned,
        Model::Dubai,
        Model::LiteEarly,
        Model::LiteEarlyUnfrozen,
        Model::LiteLate,
        Model::LiteLateUnfrozen,
        Model::FinetunedLite,
        Model::DubaiLite,
    ];

    /// Its folder's name under `models/`, and its key in stage records.
    pub fn name(self) -> &'static str {
        match self {
            Model::Early => "early",
            Model::Late => "late",
            Model::Direct => "direct",
            Model::Pooled => "pooled",
            Model::PooledHard => "pooled-hard",
            Model::Finetuned => "finetuned",
            Model::Dubai => "dubai",
            Model::LiteEarly => "lite-early",
            Model::LiteEarlyUnfrozen => "lite-early-unfrozen",
            Model::LiteLate => "lite-late",
            Model::LiteLateUnfrozen => "lite-late-unfrozen",
            Model::FinetunedLite => "finetuned-lite",
            Model::DubaiLite => "dubai-lite",
        }
    }

    /// The network its second training phase makes, for a first phase's network.
    pub fn unfrozen(self) -> Option<Model> {
        match self {
            Model::LiteEarly => Some(Model::LiteEarlyUnfrozen),
            Model::LiteLate => Some(Model::LiteLateUnfrozen),
            _ => None,
        }
    }

    /// Its folder under the study's output `out`.
    pub fn dir(self, out: &Path) -> PathBuf {
        out.join("models").join(self.name())
    }

    /// Its checkpoint's weights under `out`.
    pub fn checkpoint(self, out: &Path) -> PathBuf {
        self.dir(out).join(WEIGHTS_FILE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_model_has_its_own_folder() {
        let mut names: Vec<&str> = Model::ALL.iter().map(|m| m.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), Model::ALL.len());
        let out = Path::new("out");
        assert_eq!(
            Model::LiteEarly.unfrozen().map(|m| m.checkpoint(out)),
            Some(PathBuf::from("out/models/lite-early-unfrozen/model.bpk"))
        );
    }
}
