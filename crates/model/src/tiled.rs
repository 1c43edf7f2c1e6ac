//! Prediction on images of any size: overlapping tiles, blended with weights that fall towards
//! zero at tile edges (where the convolutions see padding), so the map has no seams. Memory
//! grows with the image only by three float planes (weighted sums); the network's activations
//! stay those of one batch of tiles.
//!
//! Every tile is normalised by one scale, the mean of all the image's measurements, so tiles
//! without a measurement still predict on the image's scale and neighbours agree.

use burn::tensor::Device;
use burn::tensor::activation::sigmoid;
use energymap_data::{Grid, Measurements};
use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::example::{Example, RGB_MEAN, RGB_STD};
use crate::net::{EnergyNet, to_vec};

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
}

impl Default for TileOptions {
    fn default() -> Self {
        Self {
            tile: 256,
            overlap: 64,
            batch_size: 4,
            untraversable_cost: 250.0,
        }
    }
}

/// A predicted map and how it was made.
#[derive(Debug, Clone, PartialEq)]
pub struct TiledPrediction {
    /// e (J/m) per pixel.
    pub map: Grid<f32>,
    pub tiles: usize,
    /// The normalisation scale: the mean measured e (J/m).
    pub scale: f32,
}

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
    let scale = crate::example::scale_of(w, h, measurements)?;
    let multiple = 1usize << net.config().depth;
    let round_up = |n: usize| n.div_ceil(multiple) * multiple;
    let (tw, th) = (options.tile.min(round_up(w)), options.tile.min(round_up(h)));
    net.config().check_input(tw, th)?;
    let overlap = options.overlap.min(tw.min(th) / 2);
    let windows: Vec<(usize, usize)> = starts(h, th, overlap)
        .into_iter()
        .flat_map(|y| starts(w, tw, overlap).into_iter().map(move |x| (x, y)))
        .collect();

    // Measurements by row, so each tile finds its own with a binary search.
    let mut points: Vec<(usize, usize, f32)> = measurements
        .points()
        .iter()
        .map(|m| (m.y, m.x, m.e))
        .collect();
    points.sort_by_key(|&(y, x, _)| (y, x));

    let (wx, wy) = (ramp(tw, overlap), ramp(th, overlap));
    let mut sum_e = vec![0.0f32; w * h];
    let mut sum_p = vec![0.0f32; w * h];
    let mut sum_w = vec![0.0f32; w * h];
    let batch = options.batch_size.max(1);
    let n = tw * th;
    for (done, chunk) in windows.chunks(batch).enumerate() {
        let examples: Vec<Example> = chunk
            .iter()
            .map(|&(x0, y0)| tile_example(rgb, &points, (x0, y0), (tw, th), scale))
            .collect();
        let refs: Vec<&Example> = examples.iter().collect();
        let out = net.forward(&refs, device)?;
        let b = chunk.len();
        let e = to_vec(out.clone().slice([0..b, 0..1, 0..th, 0..tw]))?;
        let p = to_vec(sigmoid(out.slice([0..b, 1..2, 0..th, 0..tw])))?;
        for (k, &(x0, y0)) in chunk.iter().enumerate() {
            for (ty, &wt_y) in wy.iter().enumerate().take(th.min(h - y0)) {
                let row = (y0 + ty) * w + x0;
                for (tx, &wt_x) in wx.iter().enumerate().take(tw.min(w - x0)) {
                    let weight = wt_x * wt_y;
                    let i = k * n + ty * tw + tx;
                    sum_e[row + tx] += weight * (e[i] * scale).max(0.0);
                    sum_p[row + tx] += weight * p[i];
                    sum_w[row + tx] += weight;
                }
            }
        }
        progress(((done + 1) * batch).min(windows.len()), windows.len());
    }
    for ((e, p), wt) in sum_e.iter_mut().zip(&sum_p).zip(&sum_w) {
        *e = if p / wt > 0.5 {
            options.untraversable_cost
        } else {
            *e / wt
        };
    }
    drop(sum_p);
    drop(sum_w);
    let map = Grid::from_vec(w, h, sum_e).expect("one value per pixel");
    Ok(TiledPrediction {
        map,
        tiles: windows.len(),
        scale,
    })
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

/// The network input of one tile; pixels past the image repeat its edge and have no
/// measurement.
fn tile_example(
    rgb: &RgbImage,
    points: &[(usize, usize, f32)],
    (x0, y0): (usize, usize),
    (tw, th): (usize, usize),
    scale: f32,
) -> Example {
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    let n = tw * th;
    let mut input = vec![0.0f32; 4 * n];
    for ty in 0..th {
        let y = (y0 + ty).min(h - 1);
        for tx in 0..tw {
            let x = (x0 + tx).min(w - 1);
            let px = rgb.get_pixel(x as u32, y as u32).0;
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
