//! `cargo xtask reproduce`: the flags of the study (`energymap_study`).

#[derive(clap::Args)]
pub struct Args {
    /// Reduced scale (the default): fewer images and epochs, a few minutes.
    #[arg(long, conflicts_with = "full")]
    quick: bool,
    /// The reference's scale; may take hours.
    #[arg(long)]
    full: bool,
    /// Run only these experiments, comma-separated (see the list printed by a normal run).
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Rerun stages even when their inputs are unchanged.
    #[arg(long)]
    force: bool,
    /// Where the networks run: `cpu` (burn's flex backend), or a device of a backend
    /// compiled in with a feature (`--features cuda` or `wgpu`).
    #[arg(long, default_value = "cpu")]
    device: String,
    /// The networks' head, instead of the profile's: `direct` (the reference's U-Net),
    /// `pooled` (soft segments taking the mean measurement on them) or `pooled-hard` (each
    /// pixel taking its most likely segment's).
    #[arg(long)]
    head: Option<energymap_model::Head>,
    /// How the pretrained-encoder networks pretrain: `frozen-first` (the profile's: the
    /// encoder frozen, then every weight at a tenth of the step size) or `unfrozen` (every
    /// weight from the start, then the same second phase).
    #[arg(long, default_value = "frozen-first")]
    encoder_schedule: energymap_study::EncoderSchedule,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    energymap_study::run(&energymap_study::Options {
        full: args.full,
        only: args.only.clone(),
        seed: args.seed,
        force: args.force,
        device: args.device.clone(),
        head: args.head,
        encoder_schedule: args.encoder_schedule,
    })
}
