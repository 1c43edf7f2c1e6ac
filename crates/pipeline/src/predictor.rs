//! Map predictors: the U-Net and the GP baseline behind one trait, for measured crops
//! (batched) and for whole images of any size (the U-Net tile by tile).

use std::path::Path;

use energymap_data::Measurements;

use energymap_eval::{Calibration, SpreadSource};
use energymap_gp_baseline::{GpError, ReconstructOptions, reconstruct};
use energymap_grid::EnergyMap;
use energymap_grid::Grid;
use energymap_model::{
    Device, EnergyNet, Example, ReadWindow, TileOptions, TilePredictor, UncertainRows,
};

use crate::error::{PipelineError, Result};
use crate::measured::Measured;

/// A method that makes energy maps (J/m) from an image and its measurements.
pub trait MapPredictor {
    /// Short name for tables and files ("unet", "gp").
    fn name(&self) -> &'static str;

    /// One map per measured crop, each of its crop's size, in order.
    fn predict(&self, crops: &Measured, gsd_m: f64) -> Result<Vec<EnergyMap>>;

    /// The map of a whole `width` x `height` image, made band by band as a writer pulls rows
    /// (see [`MapRows`]), reading the image through `read` only where it needs it; `progress`
    /// sees (done, total) work units.
    fn stream<'a>(
        &'a self,
        size: (usize, usize),
        measurements: &Measurements,
        gsd_m: f64,
        read: Box<ReadWindow<'a>>,
        progress: Box<dyn FnMut(usize, usize) + 'a>,
    ) -> Result<Streamed<'a>>;

    /// Bytes a method that makes the map of a `size` image whole holds at once; `None` for
    /// one that streams it, whatever the size.
    fn whole_map_bytes(&self, _size: (usize, usize)) -> Option<u64> {
        None
    }

    /// The map rows of piece `shard` (0-based) of `of`, each piece equal to those rows of the
    /// whole map; an error for a method that cannot make part of a map alone.
    fn shard_rows(
        &self,
        _size: (usize, usize),
        _measurements: &Measurements,
        _shard: usize,
        _of: usize,
    ) -> Result<std::ops::Range<usize>> {
        Err(whole_map_only(self.name()))
    }

    /// Like [`stream_from`](Self::stream_from), but every fill also writes the rows'
    /// uncertainty (a standard deviation of e, and the probability of being untraversable);
    /// an error for a method that states none.
    fn stream_uncertain_from<'a>(
        &'a self,
        _size: (usize, usize),
        _measurements: &Measurements,
        _gsd_m: f64,
        _first_row: usize,
        _read: Box<ReadWindow<'a>>,
        _progress: Box<dyn FnMut(usize, usize) + 'a>,
    ) -> Result<Streamed<'a>> {
        Err(PipelineError::Invalid(format!(
            "the {} states no uncertainty",
            self.name().to_uppercase()
        )))
    }

    /// How far the method's uncertainty was found to hold, when it was calibrated.
    fn calibration(&self) -> Option<&Calibration> {
        None
    }

    /// The ground sample distance (m/px) the method must see an image at, where it has one
    /// (a network, at its training GSD): [`stream_rescaled`](crate::stream_rescaled) puts an
    /// image at another GSD onto it.
    fn gsd_m(&self) -> Option<f64> {
        None
    }

    /// Like [`stream`](Self::stream), but the first row the writer pulls is `first_row`.
    fn stream_from<'a>(
        &'a self,
        size: (usize, usize),
        measurements: &Measurements,
        gsd_m: f64,
        first_row: usize,
        read: Box<ReadWindow<'a>>,
        progress: Box<dyn FnMut(usize, usize) + 'a>,
    ) -> Result<Streamed<'a>> {
        if first_row != 0 {
            return Err(whole_map_only(self.name()));
        }
        self.stream(size, measurements, gsd_m, read, progress)
    }
}

/// The error of a method asked for part of a map it can only make whole.
fn whole_map_only(name: &str) -> PipelineError {
    PipelineError::Invalid(format!(
        "the {} makes its map whole and cannot predict part of it: shard with the network",
        name.to_uppercase()
    ))
}

/// Fills map rows in order: `fill(y0, rows, uncertainty)` writes the rows from `y0` on into
/// `rows` (whole rows), and their uncertainty where the stream was opened for it, each call
/// starting where the last ended.
pub type MapRows<'a> =
    Box<dyn for<'r> FnMut(usize, &mut [f32], Option<UncertainRows<'r>>) -> Result<()> + 'a>;

/// A map being streamed, and what the method says of how it is made.
pub struct Streamed<'a> {
    /// Pulls the map's rows (J/m) in order.
    pub fill: MapRows<'a>,
    /// Work units `progress` counts to (tiles for the U-Net).
    pub work: usize,
    /// The method's details for a report (tiles and scale, or the GP's fit).
    pub detail: serde_json::Value,
}

/// The network, predicting crops in batches and whole images in overlapping tiles.
pub struct UNetPredictor {
    /// The trained network.
    pub net: EnergyNet,
    /// Where its forward passes run.
    pub device: Device,
    /// Crops per forward pass, and the tiling of whole images.
    pub tiles: TileOptions,
    /// The checkpoint's calibration of its uncertainty, when it has one.
    pub calibration: Option<Calibration>,
    /// The ground sample distance (m/px) it was trained at, where its checkpoint says.
    pub gsd_m: Option<f64>,
}

impl UNetPredictor {
    /// A network in batches of 4 and tiles of 256 px overlapping by 64; `untraversable_cost`
    /// is written where it calls the ground untraversable (NaN to leave it unpriced).
    pub fn new(net: EnergyNet, device: &Device, untraversable_cost: f32) -> Self {
        Self {
            net,
            device: device.clone(),
            tiles: TileOptions {
                untraversable_cost,
                ..TileOptions::default()
            },
            calibration: None,
            gsd_m: None,
        }
    }

    /// A checkpoint (`model.bpk`, or the folder holding it), loaded onto `device`.
    pub fn load(path: &Path, device: &Device, untraversable_cost: f32) -> Result<Self> {
        let (net, meta) = EnergyNet::load(&energymap_model::weights_path(path), None, device)?;
        Ok(Self {
            gsd_m: meta.gsd_m(),
            calibration: meta.calibration,
            ..Self::new(net, device, untraversable_cost)
        })
    }

    /// Maps of network inputs, `batch_size` at a time.
    pub fn predict_examples(&self, examples: &[Example]) -> Result<Vec<Grid<f32>>> {
        let t = &self.tiles;
        Ok(self.net.predict_batched(
            examples,
            t.untraversable_cost,
            t.batch_size,
            t.average_views,
            &self.device,
        )?)
    }
}

impl MapPredictor for UNetPredictor {
    fn name(&self) -> &'static str {
        "unet"
    }

    fn predict(&self, crops: &Measured, gsd_m: f64) -> Result<Vec<EnergyMap>> {
        let t = &self.tiles;
        let maps = self.net.predict_batched(
            &crops.examples,
            f32::NAN,
            t.batch_size,
            t.average_views,
            &self.device,
        )?;
        maps.into_iter()
            .map(|m| Ok(EnergyMap::new(m, gsd_m)?))
            .collect()
    }

    fn stream<'a>(
        &'a self,
        size: (usize, usize),
        measurements: &Measurements,
        gsd_m: f64,
        read: Box<ReadWindow<'a>>,
        progress: Box<dyn FnMut(usize, usize) + 'a>,
    ) -> Result<Streamed<'a>> {
        self.stream_from(size, measurements, gsd_m, 0, read, progress)
    }

    fn shard_rows(
        &self,
        size: (usize, usize),
        measurements: &Measurements,
        shard: usize,
        of: usize,
    ) -> Result<std::ops::Range<usize>> {
        let tiles = TilePredictor::new(&self.net, size, measurements, &self.tiles, &self.device)?;
        Ok(tiles.shard_rows(shard, of)?)
    }

    fn stream_from<'a>(
        &'a self,
        size: (usize, usize),
        measurements: &Measurements,
        _gsd_m: f64,
        first_row: usize,
        read: Box<ReadWindow<'a>>,
        progress: Box<dyn FnMut(usize, usize) + 'a>,
    ) -> Result<Streamed<'a>> {
        let tiles = TilePredictor::new(&self.net, size, measurements, &self.tiles, &self.device)?;
        self.stream_tiles(tiles, first_row, read, progress)
    }

    fn stream_uncertain_from<'a>(
        &'a self,
        size: (usize, usize),
        measurements: &Measurements,
        _gsd_m: f64,
        first_row: usize,
        read: Box<ReadWindow<'a>>,
        progress: Box<dyn FnMut(usize, usize) + 'a>,
    ) -> Result<Streamed<'a>> {
        let tiles = TilePredictor::new(&self.net, size, measurements, &self.tiles, &self.device)?;
        // The spread its calibration was fitted on; uncalibrated, the 8 views'.
        let spread = self
            .calibration
            .as_ref()
            .map_or(SpreadSource::Views, |c| c.spread.clone());
        self.stream_tiles(tiles.uncertain_from(spread), first_row, read, progress)
    }

    fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    fn gsd_m(&self) -> Option<f64> {
        self.gsd_m
    }
}

impl UNetPredictor {
    /// Streams the rows of `tiles` from `first_row` on, with their uncertainty when asked.
    fn stream_tiles<'a>(
        &'a self,
        mut tiles: TilePredictor<'a>,
        first_row: usize,
        mut read: Box<ReadWindow<'a>>,
        mut progress: Box<dyn FnMut(usize, usize) + 'a>,
    ) -> Result<Streamed<'a>> {
        tiles.start_at(first_row)?;
        let work = tiles.tiles();
        let detail = serde_json::json!({ "tiles": work, "scale_j_per_m": tiles.scale() });
        let fill = move |y0: usize, rows: &mut [f32], u: Option<UncertainRows<'_>>| -> Result<()> {
            match u {
                Some(u) => tiles.rows_uncertain(read.as_mut(), y0, rows, u, progress.as_mut())?,
                None => tiles.rows(read.as_mut(), y0, rows, progress.as_mut())?,
            }
            Ok(())
        };
        Ok(Streamed {
            fill: Box::new(fill),
            work,
            detail,
        })
    }
}

/// The GP baseline: a reconstruction from the measurements alone, the image unused.
pub struct GpPredictor {
    /// How the GP is fitted and solved.
    pub options: ReconstructOptions,
    /// How far its posterior sd holds (`energymap calibrate --method gp`), when calibrated.
    pub calibration: Option<Calibration>,
}

impl GpPredictor {
    /// The default reconstruction, its fit subsample and inducing points drawn from `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            options: ReconstructOptions {
                seed,
                ..ReconstructOptions::default()
            },
            calibration: None,
        }
    }

    /// The posterior mean map of one crop's measurements. Too few to fit a GP to (a crop the
    /// transects barely touched) give their mean everywhere, the best a baseline can say.
    pub fn map(&self, measurements: &Measurements, gsd_m: f64) -> Result<Grid<f32>> {
        match reconstruct(measurements, gsd_m, &self.options) {
            Ok(r) => Ok(r.map.mean),
            Err(GpError::TooFewMeasurements(n)) => {
                let mean = measurements.mean().ok_or_else(|| {
                    PipelineError::Invalid(format!("no measurements to map from ({n})"))
                })?;
                Ok(Grid::filled(
                    measurements.width(),
                    measurements.height(),
                    mean,
                ))
            }
            Err(e) => Err(e.into()),
        }
    }
}

impl MapPredictor for GpPredictor {
    fn name(&self) -> &'static str {
        "gp"
    }

    fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    /// The mean, the variance and the fit's working plane, f32 each.
    fn whole_map_bytes(&self, (w, h): (usize, usize)) -> Option<u64> {
        Some((w * h * 4 * 3) as u64)
    }

    fn predict(&self, crops: &Measured, gsd_m: f64) -> Result<Vec<EnergyMap>> {
        // The GP never calls ground untraversable; a mean below zero (extrapolation far from
        // the measurements) is no energy a robot can spend.
        crops
            .samples
            .iter()
            .map(|s| {
                let map = self.map(&s.measurements, gsd_m)?.map(|&e| e.max(0.0));
                Ok(EnergyMap::new(map, gsd_m)?)
            })
            .collect()
    }

    fn stream<'a>(
        &'a self,
        size: (usize, usize),
        measurements: &Measurements,
        gsd_m: f64,
        _read: Box<ReadWindow<'a>>,
        progress: Box<dyn FnMut(usize, usize) + 'a>,
    ) -> Result<Streamed<'a>> {
        self.stream_whole(size, measurements, gsd_m, false, progress)
    }

    /// The posterior standard deviation of the latent map (noise left out: the map's
    /// uncertainty, not a new measurement's); the GP never calls ground untraversable.
    fn stream_uncertain_from<'a>(
        &'a self,
        size: (usize, usize),
        measurements: &Measurements,
        gsd_m: f64,
        first_row: usize,
        _read: Box<ReadWindow<'a>>,
        progress: Box<dyn FnMut(usize, usize) + 'a>,
    ) -> Result<Streamed<'a>> {
        if first_row != 0 {
            return Err(whole_map_only(self.name()));
        }
        self.stream_whole(size, measurements, gsd_m, true, progress)
    }
}

impl GpPredictor {
    /// The GP's map (and its variance) made whole, then handed out row by row.
    fn stream_whole<'a>(
        &'a self,
        (w, _): (usize, usize),
        measurements: &Measurements,
        gsd_m: f64,
        variance: bool,
        mut progress: Box<dyn FnMut(usize, usize) + 'a>,
    ) -> Result<Streamed<'a>> {
        let options = ReconstructOptions {
            variance,
            ..self.options.clone()
        };
        let r = reconstruct(measurements, gsd_m, &options)?;
        progress(1, 1);
        let detail = serde_json::json!({
            "gp": r.method.name(),
            "inducing": r.inducing,
            "length_scale_m": r.params.length_scale,
        });
        let (map, var) = (r.map.mean, r.map.variance);
        let fill = move |y0: usize, rows: &mut [f32], u: Option<UncertainRows<'_>>| -> Result<()> {
            let from = y0 * w;
            let band = from..from + rows.len();
            let beyond = || {
                PipelineError::Invalid(format!(
                    "map rows from {y0} asked for beyond the map's {} rows",
                    map.height()
                ))
            };
            rows.copy_from_slice(map.as_slice().get(band.clone()).ok_or_else(beyond)?);
            if let Some(u) = u {
                let var = var.as_ref().ok_or_else(|| {
                    PipelineError::Invalid("the GP's map was made without its variance".into())
                })?;
                let v = var.as_slice().get(band).ok_or_else(beyond)?;
                for (s, &v) in u.spread.iter_mut().zip(v) {
                    *s = v.max(0.0).sqrt();
                }
                u.untraversable.fill(0.0);
            }
            Ok(())
        };
        Ok(Streamed {
            fill: Box::new(fill),
            work: 1,
            detail,
        })
    }
}
