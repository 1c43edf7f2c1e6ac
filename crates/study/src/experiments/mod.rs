//! One file per experiment of the study, in the order of the table of experiments
//! ([`crate::EXPERIMENTS`]) that names them.

pub(crate) mod active_sampling;
pub(crate) mod baselines;
pub(crate) mod dataset;
pub(crate) mod finetune_new_robot;
pub(crate) mod finetune_options;
pub(crate) mod fusion_ablation;
pub(crate) mod gp_sampling;
pub(crate) mod head_ablation;
pub(crate) mod heldout_transects;
pub(crate) mod map_building;
pub(crate) mod measurement_ablation;
pub(crate) mod path_planning;
pub(crate) mod real_imagery;
pub(crate) mod scaling;
pub(crate) mod scene_samples;
pub(crate) mod similar_area;
pub(crate) mod transect_coverage;
pub(crate) mod transect_density;
pub(crate) mod uncertainty;
