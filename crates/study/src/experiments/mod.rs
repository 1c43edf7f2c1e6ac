//! One file per experiment of the study (the dataset, transect coverage, scene samples and
//! the GP's sampling comparison stay in the crate root, which the table of experiments names).

pub(crate) mod baselines;
pub(crate) mod finetune_new_robot;
pub(crate) mod finetune_options;
pub(crate) mod fusion_ablation;
pub(crate) mod head_ablation;
pub(crate) mod heldout_transects;
pub(crate) mod map_building;
pub(crate) mod measurement_ablation;
pub(crate) mod path_planning;
pub(crate) mod real_imagery;
pub(crate) mod scaling;
pub(crate) mod similar_area;
