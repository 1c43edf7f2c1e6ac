//! Prediction on images of any size: overlapping tiles, blended with weights that fall towards
//! zero at tile edges (where the convolutions see padding), so the map has no seams. The map is
//! made band by band ([`TilePredictor`]): memory holds one band of image rows and three float
//! planes about two tiles high, whatever the image's height, and the network's activations of one
//! batch of tiles.
//!
//! Every tile is normalised by one scale, the mean of all the image's measurements, so tiles
//! without a measurement still predict on the image's scale and neighbours agree.

use burn::tensor::Device;
use energymap_data::Measurements;
use energymap_eval::SpreadSource;
use energymap_grid::Grid;
use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::example::{Example, RGB_MEAN, RGB_STD};
use crate::net::EnergyNet;

/// How an image is cut into tiles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TileOptions {
    /// Tile side (px); a multiple of 2^depth. Images smaller than a tile use one tile of their
    /// own size rounded up to 2^depth, padded by repeating the edge.
    pub tile: usize,
    /// Pixels shared by neighbouring tiles (at least); the blend ramps over them.
    pub overlap: usize,
    /// Tiles per forward pass.
    pub batch_size: usize,
    /// J/m given to pixels the network calls untraversable.
    pub untraversable_cost: f32,
    /// Each tile's output is the mean over its 8 turns and mirrorings
    /// ([`EnergyNet::predict_averaged`]): steadier maps for 8 times the inference.
    #[serde(default)]
    pub average_views: bool,
}

impl Default for TileOptions {
    fn default() -> Self {
        Self {
            tile: 256,
            overlap: 64,
            batch_size: 4,
            untraversable_cost: 250.0,
            average_views: false,
        }
    }
}

/// A predicted map and how it was made.
#[derive(Debug, Clone, PartialEq)]
pub struct TiledPrediction {
    /// e (J/m) per pixel.
    pub map: Grid<f32>,
    /// Tiles run.
    pub tiles: usize,
    /// The normalisation scale: the mean measured e (J/m).
    pub scale: f32,
}

/// Where a streaming prediction reads its image: `read(x0, y0, w, h)` gives any window of it
/// on demand, so an orthophoto larger than memory is never held whole.
pub type ReadWindow<'a> =
    dyn FnMut(usize, usize, usize, usize) -> std::result::Result<RgbImage, BoxError> + 'a;

/// The error of an image source, whatever its crate.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// Predicts the energy map of `rgb` (any size) from its `measurements`, calling
/// `progress(done, total)` after each batch of tiles.
pub fn predict_tiled(
    net: &EnergyNet,
    rgb: &RgbImage,
    measurements: &Measurements,
    options: &TileOptions,
    device: &Device,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<TiledPrediction> {
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    let mut predictor = TilePredictor::new(net, (w, h), measurements, options, device)?;
    let mut map = vec![0.0f32; w * h];
    let mut read = |x0: usize, y0: usize, w: usize, h: usize| {
        Ok(image::imageops::crop_imm(rgb, x0 as u32, y0 as u32, w as u32, h as u32).to_image())
    };
    predictor.rows(&mut read, 0, &mut map, progress)?;
    Ok(TiledPrediction {
        map: Grid::from_vec(w, h, map).expect("one value per pixel"),
        tiles: predictor.tiles(),
        scale: predictor.scale(),
    })
}

/// A prediction made band by band: [`rows`](Self::rows) hands out finished map rows in order,
/// running only the tile rows they need. Memory: the image band and three float planes of
/// about two tile heights (five with [`uncertain`](Self::uncertain)), whatever the image's
/// height.
pub struct TilePredictor<'a> {
    net: &'a EnergyNet,
    device: &'a Device,
    untraversable_cost: f32,
    batch: usize,
    average_views: bool,
    size: (usize, usize),
    tile: (usize, usize),
    xs: Vec<usize>,
    ys: Vec<usize>,
    next_row: usize,
    /// Measurements by row, so each tile finds its own with a binary search.
    points: Vec<(usize, usize, f32)>,
    scale: f32,
    ramps: (Vec<f32>, Vec<f32>),
    /// Weighted sums for rows `acc_y0..`: e, untraversable probability, weight.
    acc_y0: usize,
    sums: [Vec<f32>; 3],
    /// With uncertainty, per pixel over the tiles so far: the weighted mean of the views'
    /// mean e (unclamped, J/m) and the weighted sum of squared deviations, pooled as West's
    /// weighted update does (each tile adding its weight times its views' variance, and the
    /// deviation of its mean), which keeps a small spread that a sum of squares would round
    /// away.
    moments: Option<[Vec<f32>; 2]>,
    /// Where the spread comes from, with `moments`.
    spread: SpreadSource,
    tiles_done: usize,
}

/// Rows of a map's uncertainty ([`TilePredictor::rows_uncertain`]), the same rows as the map's.
pub struct UncertainRows<'r> {
    /// Standard deviation of e (J/m) over the 8 views of every tile covering the pixel,
    /// pooled with the blend's weights.
    pub spread: &'r mut [f32],
    /// Probability of being untraversable: the views' mean, blended.
    pub untraversable: &'r mut [f32],
}

impl<'a> TilePredictor<'a> {
    /// Plans the tiles of a `size` (width, height) image.
    pub fn new(
        net: &'a EnergyNet,
        size: (usize, usize),
        measurements: &Measurements,
        options: &TileOptions,
        device: &'a Device,
    ) -> Result<Self> {
        let (w, h) = size;
        let scale = crate::example::scale_of(w, h, measurements)?;
        let multiple = 1usize << net.config().depth;
        let round_up = |n: usize| n.div_ceil(multiple) * multiple;
        let (tw, th) = (options.tile.min(round_up(w)), options.tile.min(round_up(h)));
        net.config().check_input(tw, th)?;
        let overlap = options.overlap.min(tw.min(th) / 2);
        let mut points: Vec<(usize, usize, f32)> = measurements
            .points()
            .iter()
            .map(|m| (m.y, m.x, m.e))
            .collect();
        points.sort_by_key(|&(y, x, _)| (y, x));
        Ok(Self {
            net,
            device,
            untraversable_cost: options.untraversable_cost,
            batch: options.batch_size.max(1),
            average_views: options.average_views,
            size,
            tile: (tw, th),
            xs: starts(w, tw, overlap),
            ys: starts(h, th, overlap),
            next_row: 0,
            points,
            scale,
            ramps: (ramp(tw, overlap), ramp(th, overlap)),
            acc_y0: 0,
            sums: [Vec::new(), Vec::new(), Vec::new()],
            moments: None,
            spread: SpreadSource::Views,
            tiles_done: 0,
        })
    }

    /// Also measures each pixel's uncertainty, for [`rows_uncertain`](Self::rows_uncertain):
    /// every tile runs its 8 turns and mirrorings (as `average_views` does, so the map is the
    /// view-averaged one) and their spread is kept.
    pub fn uncertain(self) -> Self {
        self.uncertain_from(SpreadSource::Views)
    }

    /// [`uncertain`](Self::uncertain) with the spread from `spread`: with a variance head
    /// alone each tile runs once, and the map is the plain one.
    pub fn uncertain_from(mut self, spread: SpreadSource) -> Self {
        self.average_views = spread.uses_views();
        self.moments = Some([Vec::new(), Vec::new()]);
        self.spread = spread;
        self
    }

    /// Tiles in the whole image.
    pub fn tiles(&self) -> usize {
        self.xs.len() * self.ys.len()
    }

    /// The normalisation scale: the mean measured e (J/m).
    pub fn scale(&self) -> f32 {
        self.scale
    }

    /// The map rows of piece `shard` (0-based) of `of`: pieces split the tile rows evenly and
    /// start where a tile row starts, so each runs only the tile rows its own rows need (its
    /// first row's predecessor once more, for the blend at the seam).
    pub fn shard_rows(&self, shard: usize, of: usize) -> Result<std::ops::Range<usize>> {
        let rows = self.ys.len();
        if of == 0 || shard >= of || of > rows {
            return Err(ModelError::Io(format!(
                "shard {shard}/{of}: the map has {rows} tile rows, so 0/N to N-1/N with N from 1 \
                 to {rows}"
            )));
        }
        let start = |k: usize| match k {
            0 => 0,
            k if k == of => self.size.1,
            k => self.ys[k * rows / of],
        };
        Ok(start(shard)..start(shard + 1))
    }

    /// Starts the map at row `y0` instead of 0 (before any row is asked for): the tile rows
    /// wholly above it are never run, and every row from `y0` on comes out exactly as in a
    /// prediction from row 0, since each pixel sums the same tiles in the same order.
    pub fn start_at(&mut self, y0: usize) -> Result<()> {
        if self.acc_y0 != 0 || self.next_row != 0 || y0 > self.size.1 {
            return Err(ModelError::Io(format!(
                "start at row {y0}: only a fresh prediction of at most {} rows can skip rows",
                self.size.1
            )));
        }
        let th = self.tile.1;
        self.next_row = self.ys.partition_point(|&t| t + th <= y0);
        self.tiles_done = self.next_row * self.xs.len();
        self.acc_y0 = y0;
        Ok(())
    }

    /// Fills `out` with whole map rows from `y0` on (its length a multiple of the width),
    /// reading the image through `read`. Calls must ask for rows in order, each starting where
    /// the last ended.
    pub fn rows(
        &mut self,
        read: &mut ReadWindow,
        y0: usize,
        out: &mut [f32],
        progress: &mut dyn FnMut(usize, usize),
    ) -> Result<()> {
        self.fill_rows(read, y0, out, None, progress)
    }

    /// [`rows`](Self::rows), and the same rows of the uncertainty; only for a predictor made
    /// [`uncertain`](Self::uncertain).
    pub fn rows_uncertain(
        &mut self,
        read: &mut ReadWindow,
        y0: usize,
        out: &mut [f32],
        uncertainty: UncertainRows<'_>,
        progress: &mut dyn FnMut(usize, usize),
    ) -> Result<()> {
        if self.moments.is_none() {
            return Err(ModelError::Io(
                "uncertainty asked of a tile predictor not made uncertain".into(),
            ));
        }
        if uncertainty.spread.len() != out.len() || uncertainty.untraversable.len() != out.len() {
            return Err(ModelError::Io(format!(
                "uncertainty rows of {} and {} values for {} map values",
                uncertainty.spread.len(),
                uncertainty.untraversable.len(),
                out.len()
            )));
        }
        self.fill_rows(read, y0, out, Some(uncertainty), progress)
    }

    fn fill_rows(
        &mut self,
        read: &mut ReadWindow,
        y0: usize,
        out: &mut [f32],
        uncertainty: Option<UncertainRows<'_>>,
        progress: &mut dyn FnMut(usize, usize),
    ) -> Result<()> {
        let (w, h) = self.size;
        let n = out.len() / w;
        if y0 != self.acc_y0 || out.len() != n * w || y0 + n > h {
            return Err(ModelError::Io(format!(
                "map rows {y0}..{} asked for out of order (next row {})",
                y0 + n,
                self.acc_y0
            )));
        }
        // Rows above the next tile row's start get nothing more: run tile rows until the
        // last row asked for is among them.
        while self.next_row < self.ys.len() && self.ys[self.next_row] < y0 + n {
            self.run_tile_row(read, progress)?;
        }
        let [e, p, wt] = &mut self.sums;
        for (i, o) in out.iter_mut().enumerate() {
            *o = if p[i] / wt[i] > 0.5 {
                self.untraversable_cost
            } else {
                e[i] / wt[i]
            };
        }
        // The robot drove the measured pixels: traversable, whatever the logit says.
        let lo = self.points.partition_point(|&(y, _, _)| y < y0);
        let hi = self.points.partition_point(|&(y, _, _)| y < y0 + n);
        for &(y, x, _) in &self.points[lo..hi] {
            let i = (y - y0) * w + x;
            out[i] = e[i] / wt[i];
        }
        if let (Some(u), Some([_, m2])) = (uncertainty, &self.moments) {
            for i in 0..out.len() {
                u.spread[i] = (m2[i] / wt[i]).max(0.0).sqrt();
                u.untraversable[i] = p[i] / wt[i];
            }
        }
        let moments = self.moments.iter_mut().flatten();
        for s in self.sums.iter_mut().chain(moments) {
            s.drain(..(n * w).min(s.len()));
        }
        self.acc_y0 = y0 + n;
        Ok(())
    }

    fn run_tile_row(
        &mut self,
        read: &mut ReadWindow,
        progress: &mut dyn FnMut(usize, usize),
    ) -> Result<()> {
        let (w, h) = self.size;
        let (tw, th) = self.tile;
        let y0 = self.ys[self.next_row];
        self.next_row += 1;
        let rows = th.min(h - y0);
        // A tile row begun above a shard's first row adds only to the rows from there on.
        let skip = self.acc_y0.saturating_sub(y0);
        let band = read(0, y0, w, rows).map_err(ModelError::Source)?;
        if (band.width() as usize, band.height() as usize) != (w, rows) {
            return Err(ModelError::SizeMismatch {
                what: "an image window read",
                got: (band.width() as usize, band.height() as usize),
                want: (w, rows),
            });
        }
        let needed = (y0 + rows - self.acc_y0) * w;
        for s in self
            .sums
            .iter_mut()
            .chain(self.moments.iter_mut().flatten())
        {
            if s.len() < needed {
                s.resize(needed, 0.0);
            }
        }
        let n = tw * th;
        let total = self.tiles();
        for chunk in self.xs.chunks(self.batch) {
            let examples: Vec<Example> = chunk
                .iter()
                .map(|&x0| tile_example(&band, &self.points, (x0, y0), (tw, th), self.scale))
                .collect();
            let refs: Vec<&Example> = examples.iter().collect();
            let b = chunk.len();
            let (e, p, e_var) = if self.moments.is_some() {
                let v = self.net.raw_moments(&refs, &self.spread, self.device)?;
                (v.e_mean, v.p_mean, Some(v.e_var))
            } else if self.average_views {
                let (e, p) = self.net.raw_averaged(&refs, self.device)?;
                (e, p, None)
            } else {
                let (e, p) = self.net.raw(&refs, self.device)?;
                (e, p, None)
            };
            let (wx, wy) = &self.ramps;
            let [sum_e, sum_p, sum_w] = &mut self.sums;
            let scale = self.scale;
            for (k, &x0) in chunk.iter().enumerate() {
                for (ty, &wt_y) in wy.iter().enumerate().take(rows).skip(skip) {
                    let row = (y0 + ty - self.acc_y0) * w + x0;
                    for (tx, &wt_x) in wx.iter().enumerate().take(tw.min(w - x0)) {
                        let weight = wt_x * wt_y;
                        let i = k * n + ty * tw + tx;
                        if let (Some(var), Some([mean, m2])) = (&e_var, &mut self.moments) {
                            let (before, after) = (sum_w[row + tx], sum_w[row + tx] + weight);
                            let delta = e[i] * scale - mean[row + tx];
                            mean[row + tx] += delta * weight / after;
                            m2[row + tx] += weight * var[i] * scale * scale
                                + delta * delta * before * weight / after;
                        }
                        sum_e[row + tx] += weight * (e[i] * scale).max(0.0);
                        sum_p[row + tx] += weight * p[i];
                        sum_w[row + tx] += weight;
                    }
                }
            }
            self.tiles_done += b;
            progress(self.tiles_done, total);
        }
        Ok(())
    }
}

/// Tile origins along one axis: evenly spread, the last flush with the end, neighbours sharing
/// at least `overlap` pixels; one origin when the axis is no longer than a tile.
fn starts(len: usize, tile: usize, overlap: usize) -> Vec<usize> {
    if len <= tile {
        return vec![0];
    }
    let stride = (tile - overlap).max(1);
    let n = (len - tile).div_ceil(stride) + 1;
    (0..n).map(|i| i * (len - tile) / (n - 1)).collect()
}

/// Blend weight across a tile: 1 in the middle, falling linearly over the overlap to nearly 0
/// at the edges (never 0, so image borders covered by one tile keep a value).
fn ramp(len: usize, overlap: usize) -> Vec<f32> {
    let r = overlap.max(1) as f32;
    (0..len)
        .map(|i| ((i.min(len - 1 - i) as f32 + 0.5) / r).clamp(1e-3, 1.0))
        .collect()
}

/// The network input of one tile from the band of image rows starting at `y0`; pixels past the
/// image repeat its edge and have no measurement.
fn tile_example(
    band: &RgbImage,
    points: &[(usize, usize, f32)],
    (x0, y0): (usize, usize),
    (tw, th): (usize, usize),
    scale: f32,
) -> Example {
    let (w, h) = (band.width() as usize, band.height() as usize);
    let n = tw * th;
    let mut input = vec![0.0f32; 4 * n];
    for ty in 0..th {
        let y = ty.min(h - 1);
        for tx in 0..tw {
            let x = (x0 + tx).min(w - 1);
            let px = band.get_pixel(x as u32, y as u32).0;
            for c in 0..3 {
                input[c * n + ty * tw + tx] = (px[c] as f32 / 255.0 - RGB_MEAN) / RGB_STD;
            }
        }
    }
    let lo = points.partition_point(|&(y, _, _)| y < y0);
    let hi = points.partition_point(|&(y, _, _)| y < y0 + th);
    for &(y, x, e) in &points[lo..hi] {
        if (x0..x0 + tw).contains(&x) {
            input[3 * n + (y - y0) * tw + (x - x0)] = e / scale;
        }
    }
    Example {
        width: tw,
        height: th,
        input,
        scale,
        target: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_cover_the_axis_with_overlap() {
        assert_eq!(starts(200, 256, 64), vec![0]);
        assert_eq!(starts(256, 256, 64), vec![0]);
        let s = starts(600, 256, 64);
        assert_eq!(*s.first().unwrap(), 0);
        assert_eq!(*s.last().unwrap(), 600 - 256);
        for p in s.windows(2) {
            assert!(p[0] + 256 - p[1] >= 64, "{s:?}");
        }
    }

    #[test]
    fn ramp_is_symmetric_and_positive() {
        let r = ramp(16, 4);
        assert!(r.iter().all(|&v| v > 0.0 && v <= 1.0));
        for i in 0..16 {
            assert_eq!(r[i], r[15 - i]);
        }
        assert_eq!(r[8], 1.0);
        assert!(r[0] < 0.2);
    }
}
