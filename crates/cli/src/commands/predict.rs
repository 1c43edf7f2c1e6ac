//! `energymap predict`: an energy map from an image and its measurements, by the network
//! (streamed tile row by tile row, so an orthophoto of any size fits in memory) or the GP.
//! Georeferenced images give georeferenced maps; a folder of images gives a map each.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use energymap_data::Measurements;
use energymap_formats::MeasurementsCsv;
use energymap_geo::{MemoryCap, Orthophoto};
use energymap_model::{TileOptions, UncertainRows};
use energymap_pipeline::{Bar, GpPredictor, MapPredictor, UNetPredictor, stream_image};
use serde_json::{Value, json};

use crate::args::{CommonArgs, Method};
use crate::gsd::Source as GsdSource;

#[derive(Args)]
pub struct PredictArgs {
    /// Checkpoint (model.bpk or its folder); required with --method unet.
    #[arg(long, required_if_eq("method", "unet"))]
    model: Option<PathBuf>,
    /// RGB image of any size (GeoTIFF, TIFF, PNG, JPEG; a world file and .prj beside it place
    /// it too), or a folder of them for one map each.
    #[arg(long)]
    image: PathBuf,
    /// Measurements CSV (x_px,y_px,e_j_per_m), as `energymap ingest` writes; with a folder of
    /// images, a folder holding <image stem>.csv for each.
    #[arg(long)]
    measurements: PathBuf,
    /// Energy map to write: float32 GeoTIFF (.tif, .tiff; tiled, Deflate, placed like the
    /// image, nodata NaN) or .npy, J/m, NaN on untraversable pixels; a colour PNG with a colour
    /// bar is written beside it. With a folder of images, a folder for <stem>.tif and .png.
    #[arg(long)]
    out: PathBuf,
    /// unet: the network; gp: Gaussian-process regression from the measurements alone.
    #[arg(long, value_enum, default_value_t = Method::Unet)]
    method: Method,
    /// Ground sample distance (m/px) of a plain image (default 0.1; the GP's length scales
    /// are in metres); a georeferenced image states its own.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::positive_f64)]
    gsd: Option<f64>,
    /// Run the network at the GSD it was trained at: an image whose GSD is known
    /// (georeferenced, or --gsd) and differs is resampled to it as it is read, and the map
    /// back to the image's pixels. Off by default: on the real test tiles it helped
    /// traversability at half the scale but not the error (docs/cli.md).
    #[arg(long)]
    at_network_gsd: bool,
    /// Tile side (px) for large images (16 to 8192).
    #[arg(long, default_value_t = 256, allow_negative_numbers = true, value_parser = crate::flags::int_in(16..=8192))]
    tile: usize,
    /// Pixels shared by neighbouring tiles, blended (less than --tile).
    #[arg(long, default_value_t = 64, allow_negative_numbers = true, value_parser = crate::flags::int_in(0..=8191))]
    overlap: usize,
    /// Tiles per forward pass (1 to 1024).
    #[arg(long, default_value_t = 4, allow_negative_numbers = true, value_parser = crate::flags::int_in(1..=1024))]
    batch: usize,
    /// U-Net: each tile's map is the mean over its 8 turns and mirrorings (test-time
    /// averaging): steadier maps, 8 times the inference time.
    #[arg(long)]
    average_views: bool,
    /// Write this J/m (finite, non-negative) on pixels the network calls untraversable (the
    /// reference uses 250) instead of NaN, which `energymap plan` treats as blocked.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::flags::non_negative_f32)]
    untraversable_cost: Option<f32>,
    /// The most memory one decoding may take (MiB): an image that cannot be read by windows
    /// (PNG, JPEG, a TIFF in one huge strip), a .npy map, or the GP's whole map. Tiled and
    /// striped TIFFs stream past it.
    #[arg(long, default_value_t = 2048, value_parser = clap::value_parser!(u64).range(1..))]
    max_memory_mib: u64,
    /// Predict only piece I of N (counted from 0: `--shard 0/4` .. `3/4`): whole tile rows,
    /// with the tiles the seams need, into --out, placed where the piece lies, and
    /// <out stem>.shard.json beside it. `energymap mosaic` joins the N pieces into the map a
    /// single run writes, bit for bit. One job of a Slurm array or a Kubernetes indexed Job.
    #[arg(long, value_parser = crate::flags::shard)]
    shard: Option<(usize, usize)>,
    /// Also write the map's uncertainty beside it: <out stem>.e90.<ext>, the half-width of the
    /// 90 % interval of e (J/m; calibrated when the checkpoint was, by `energymap calibrate`,
    /// else read from the spread as a Gaussian), <out stem>.untraversable.<ext>, the
    /// probability of being untraversable, and <out stem>.uncertainty.png. The network runs
    /// each tile's 8 turns and mirrorings (so the map is the view-averaged one); the GP gives
    /// its posterior standard deviation.
    #[arg(long, conflicts_with = "shard")]
    uncertainty: bool,
    /// With --uncertainty: the calibration `energymap calibrate --out` wrote, instead of the
    /// checkpoint's (the GP's own calibration comes only this way). Uncalibrated, the GP's
    /// 90 % interval is its posterior mean ± 1.645 sd.
    #[arg(long, requires = "uncertainty")]
    calibration: Option<PathBuf>,
    #[command(flatten)]
    common: CommonArgs,
}

/// Image extensions a folder of images is read for.
const IMAGE_EXTENSIONS: [&str; 5] = ["tif", "tiff", "png", "jpg", "jpeg"];

pub fn run(a: &PredictArgs, quiet: bool) -> Result<()> {
    if a.overlap >= a.tile {
        bail!(
            "--overlap {} must be less than --tile {}",
            a.overlap,
            a.tile
        );
    }
    if a.shard.is_some() && a.image.is_dir() {
        bail!(
            "--shard: predicts a piece of one image; for a folder of images, give each job its \
             own image"
        );
    }
    let jobs = jobs(a)?;
    let method = predictor(a)?;
    let mut reports = Vec::new();
    for job in &jobs {
        let report = predict_one(a, method.as_ref(), job, quiet)
            .with_context(|| format!("predicting {}", job.image.display()))?;
        if !a.common.json && !quiet {
            println!(
                "{}x{} px map from {} measurements in {:.1} s, e {:.1} to {:.1} J/m{}",
                report["width"],
                report["height"],
                report["measurements"],
                report["seconds"].as_f64().unwrap_or(0.0),
                report["e_min_j_per_m"].as_f64().unwrap_or(0.0),
                report["e_max_j_per_m"].as_f64().unwrap_or(0.0),
                match report["crs"].as_str() {
                    Some(crs) => format!(", placed in {crs}"),
                    None => String::new(),
                }
            );
            let (own, at) = (&report["gsd_m"], &report["predicted_at_gsd_m"]);
            if let (Some(own), Some(at)) = (own.as_f64(), at.as_f64())
                && own != at
            {
                println!(
                    "predicted at the network's {at:.3} m/px (the image is at {own:.3}), \
                     resampled back to the image's pixels"
                );
            }
            println!("wrote {} and {}", job.out.display(), job.png.display());
            if let Some(u) = &job.uncertainty {
                println!(
                    "wrote {}, {} and {} ({})",
                    u.half_width.display(),
                    u.untraversable.display(),
                    u.png.display(),
                    if report["uncertainty"]["calibrated"] == true {
                        "calibrated"
                    } else {
                        "not calibrated: the spread read as a Gaussian; see `energymap calibrate`"
                    }
                );
            }
        }
        reports.push(report);
    }
    if a.common.json {
        if a.image.is_dir() {
            println!("{}", json!({ "maps": reports }));
        } else if let Some(r) = reports.pop() {
            println!("{r}");
        }
    }
    Ok(())
}

/// One image to predict: its measurements and its outputs.
struct Job {
    image: PathBuf,
    measurements: PathBuf,
    out: PathBuf,
    png: PathBuf,
    uncertainty: Option<crate::maps::UncertaintyOut>,
}

/// The images to predict, every input found and every output name checked before any work.
fn jobs(a: &PredictArgs) -> Result<Vec<Job>> {
    if !a.image.is_dir() {
        crate::maps::check_out(&a.out)?;
        let png = crate::outputs::picture_beside(&a.out, "energy map")?;
        return Ok(vec![Job {
            image: a.image.clone(),
            measurements: a.measurements.clone(),
            out: a.out.clone(),
            png,
            uncertainty: uncertainty_out(a, &a.out)?,
        }]);
    }
    if !a.measurements.is_dir() {
        bail!(
            "--measurements {}: with a folder of images, give the folder of their measurement \
             CSVs (<image stem>.csv)",
            a.measurements.display()
        );
    }
    if a.out.is_file() {
        bail!(
            "--out {}: with a folder of images, --out is a folder for their maps",
            a.out.display()
        );
    }
    let mut images: Vec<PathBuf> = std::fs::read_dir(&a.image)
        .with_context(|| format!("--image {}", a.image.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file() && IMAGE_EXTENSIONS.contains(&energymap_formats::io::extension(p).as_str())
        })
        .collect();
    images.sort();
    if images.is_empty() {
        bail!(
            "--image {}: the folder holds no images ({})",
            a.image.display(),
            IMAGE_EXTENSIONS.join(", ")
        );
    }
    let mut jobs = Vec::with_capacity(images.len());
    for image in images {
        let stem = image
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        if jobs
            .iter()
            .any(|j: &Job| j.out.file_stem() == Some(stem.as_ref()))
        {
            bail!(
                "--image {}: two images named {stem} would write one map",
                a.image.display()
            );
        }
        let measurements = a.measurements.join(format!("{stem}.csv"));
        if !measurements.is_file() {
            bail!(
                "{}: no measurements for {} (expected {stem}.csv in --measurements)",
                measurements.display(),
                image.display()
            );
        }
        let out = a.out.join(format!("{stem}.tif"));
        let png = crate::outputs::picture_beside(&out, "energy map")?;
        let uncertainty = uncertainty_out(a, &out)?;
        jobs.push(Job {
            image,
            measurements,
            out,
            png,
            uncertainty,
        });
    }
    Ok(jobs)
}

/// The map with its uncertainty beside it (calibrated by the method's calibration when it has
/// one), and what the report says of them.
fn write_uncertain(
    job: &Job,
    unc: &crate::maps::UncertaintyOut,
    method: &dyn MapPredictor,
    size: (usize, usize),
    georef: Option<energymap_geo::Georef>,
    cap: MemoryCap,
    (fill, first): (&mut energymap_pipeline::MapRows<'_>, usize),
) -> Result<(crate::maps::Written, Value)> {
    let calibration = method.calibration().cloned();
    let (written, half) = crate::maps::write_uncertain(
        &job.out,
        &job.png,
        unc,
        size,
        georef,
        cap,
        &mut |y0, band, half, p| {
            let rows = UncertainRows {
                spread: half,
                untraversable: p,
            };
            fill(first + y0, band, Some(rows))?;
            crate::maps::calibrate_rows(calibration.as_ref(), half, p);
            Ok(())
        },
    )?;
    let report = json!({
        "e90": unc.half_width.display().to_string(),
        "untraversable": unc.untraversable.display().to_string(),
        "png": unc.png.display().to_string(),
        "calibrated": calibration.is_some(),
        "calibration": calibration,
        "e90_range_j_per_m": half.range.map(|(lo, hi)| [lo, hi]),
    });
    Ok((written, report))
}

/// The uncertainty files beside `out`, when asked for.
fn uncertainty_out(
    a: &PredictArgs,
    out: &std::path::Path,
) -> Result<Option<crate::maps::UncertaintyOut>> {
    a.uncertainty
        .then(|| crate::maps::UncertaintyOut::beside(out))
        .transpose()
}

/// The method, loaded once for every image.
fn predictor(a: &PredictArgs) -> Result<Box<dyn MapPredictor>> {
    let calibration = || {
        a.calibration
            .as_deref()
            .map(crate::commands::calibrate::read_calibration)
            .transpose()
    };
    Ok(match a.method {
        Method::Unet => {
            let device = energymap_model::device(&a.common.device)?;
            let model = a.model.as_deref().context("--method unet needs --model")?;
            let cost = a.untraversable_cost.unwrap_or(f32::NAN);
            let mut unet = UNetPredictor::load(model, &device, cost)?;
            if let Some(c) = calibration()? {
                unet.calibration = Some(c);
            }
            unet.tiles = TileOptions {
                tile: a.tile,
                overlap: a.overlap,
                batch_size: a.batch,
                untraversable_cost: cost,
                average_views: a.average_views,
            };
            Box::new(unet)
        }
        Method::Gp => {
            let calibration = calibration()?;
            if calibration
                .as_ref()
                .is_some_and(|c| c.spread.head().is_some())
            {
                bail!(
                    "--calibration: that calibration is a network's variance head, not the GP's; \
                     calibrate the GP with `energymap calibrate --method gp --out FILE`"
                );
            }
            Box::new(GpPredictor {
                calibration,
                ..GpPredictor::new(a.common.seed)
            })
        }
    })
}

/// The manifest a shard writes beside its piece: its path and text.
fn shard_manifest(
    job: &Job,
    (shard, of): (usize, usize),
    rows: &std::ops::Range<usize>,
    (width, height): (usize, usize),
) -> (PathBuf, String) {
    let path = crate::shards::manifest_of(&job.out);
    let text = serde_json::to_string_pretty(&crate::shards::Manifest {
        shard,
        of,
        rows: (rows.start, rows.end),
        width,
        height,
        image: job.image.display().to_string(),
    })
    .unwrap_or_default();
    (path, text)
}

/// Whether to predict at the network's GSD: `--at-network-gsd`, which needs the image's.
fn at_network_gsd(a: &PredictArgs, job: &Job, source: GsdSource) -> Result<bool> {
    if a.at_network_gsd && source == GsdSource::Default {
        bail!(
            "--at-network-gsd: {} states no GSD; give --gsd or a georeferenced image",
            job.image.display()
        );
    }
    Ok(a.at_network_gsd)
}

fn predict_one(
    a: &PredictArgs,
    method: &dyn MapPredictor,
    job: &Job,
    quiet: bool,
) -> Result<Value> {
    let cap = MemoryCap::mib(a.max_memory_mib);
    let mut ortho = Orthophoto::open(&job.image, cap)?;
    let (w, h) = ortho.size();
    let georef = ortho.georef().cloned();
    let (gsd, gsd_source) = crate::gsd::resolve(a.gsd, georef.as_ref(), &job.image, (w, h))?;
    let measurements = Measurements::read_csv(&job.measurements, w, h)?;
    if measurements.is_empty() {
        bail!(
            "{}: no measurements; a map needs at least one",
            job.measurements.display()
        );
    }
    if let Some(bytes) = method.whole_map_bytes((w, h)) {
        let name = method.name().to_uppercase();
        cap.check(
            &job.image,
            &format!("the {name}'s map"),
            bytes,
            &format!("the {name} reconstructs maps whole; use --method unet, which streams"),
        )?;
    }
    let rows = match a.shard {
        Some((i, n)) => method.shard_rows((w, h), &measurements, i, n)?,
        None => 0..h,
    };
    let piece_georef = georef.as_ref().map(|g| g.rows_from(rows.start));
    let manifest = a
        .shard
        .map(|shard| shard_manifest(job, shard, &rows, (w, h)));
    if let Some((path, _)) = &manifest {
        energymap_formats::io::OutputSet::check(&[path.as_path()])?;
    }
    let start = Instant::now();
    let bar = Bar::new(0, "tiles", quiet);
    // The network fills the map tile row by tile row from windows of the image, the GP from
    // its whole map.
    let read = Box::new(|x0, y0, w, h| Ok(ortho.window(x0, y0, w, h)?));
    let progress = Box::new(|done: usize, _| bar.set(done as u64, String::new));
    let resample = at_network_gsd(a, job, gsd_source)?;
    let uncertain = job.uncertainty.is_some();
    let streamed = stream_image(
        method,
        (w, h),
        &measurements,
        gsd,
        resample,
        rows.start,
        uncertain,
        read,
        progress,
    );
    let (mut streamed, predicted_at) = streamed.with_context(|| {
        format!(
            "the map of {} from {}",
            job.image.display(),
            job.measurements.display()
        )
    })?;
    bar.set_length(streamed.work as u64);
    let first = rows.start;
    let mut uncertainty_report = Value::Null;
    let written = match &job.uncertainty {
        None => crate::maps::write_with(
            &job.out,
            &job.png,
            (w, rows.len()),
            piece_georef,
            cap,
            &mut |y0, band| Ok((streamed.fill)(first + y0, band, None)?),
            manifest.as_ref().map(|(p, t)| (p.as_path(), t.as_str())),
        )?,
        Some(unc) => {
            let size = (w, rows.len());
            let (written, report) = write_uncertain(
                job,
                unc,
                method,
                size,
                piece_georef,
                cap,
                (&mut streamed.fill, first),
            )?;
            uncertainty_report = report;
            written
        }
    };
    let detail = std::mem::take(&mut streamed.detail);
    drop(streamed);
    bar.finish();
    let (lo, hi) = written.range.unwrap_or((0.0, 0.0));
    Ok(json!({
        "image": job.image.display().to_string(),
        "map": job.out.display().to_string(),
        "png": job.png.display().to_string(),
        "width": w,
        "height": h,
        "rows": [rows.start, rows.end],
        "shard": a.shard.map(|(i, n)| json!({ "index": i, "of": n })),
        "gsd_m": gsd,
        "gsd_source": gsd_source.name(),
        "predicted_at_gsd_m": predicted_at,
        "crs": georef.as_ref().map(|g| g.crs.name()),
        "measurements": measurements.len(),
        "e_min_j_per_m": lo,
        "e_max_j_per_m": hi,
        "seconds": start.elapsed().as_secs_f64(),
        "detail": detail,
        "uncertainty": uncertainty_report,
    }))
}
