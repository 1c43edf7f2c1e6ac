//! Prediction at the network's ground sample distance for an image taken at another.
//!
//! A network trained at 0.1 m/px sees a 2 cm/px drone orthophoto as ground five times
//! closer than any it learned from: roofs larger than its receptive field, grass blades as
//! texture. So the image is predicted at the network's GSD: its windows resampled as the
//! network reads them (a triangle filter), its measurements pooled into the coarser or finer
//! pixels (length-weighted, as a log is over the pixels it crossed), and the map, with its
//! uncertainty, interpolated back to the image's pixels (bilinear), row by row as the writer
//! pulls them, so nothing is held whole.

use std::collections::VecDeque;

use energymap_data::Measurements;
use energymap_grid::Grid;
use energymap_model::{ReadWindow, UncertainRows};
use image::imageops::{FilterType, resize};

use crate::error::{PipelineError, Result};
use crate::predictor::{MapPredictor, MapRows, Streamed};

/// GSDs closer than this relative difference are taken as one (no resampling).
pub const SAME_GSD: f64 = 0.02;

/// The network's pixel grid over an image at another GSD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rescale {
    /// Network pixels per image pixel: the image's GSD over the network's.
    pub factor: f64,
    /// The image's size (px).
    pub image: (usize, usize),
    /// The image's size at the network's GSD (px).
    pub network: (usize, usize),
}

impl Rescale {
    /// The grid that puts a `size` image at `image_gsd_m` onto `network_gsd_m`; `None` when
    /// the two agree within [`SAME_GSD`].
    pub fn between(
        image_gsd_m: f64,
        network_gsd_m: f64,
        size: (usize, usize),
    ) -> Result<Option<Self>> {
        let valid = |g: f64| g.is_finite() && g > 0.0;
        if !valid(image_gsd_m) || !valid(network_gsd_m) {
            return Err(PipelineError::Invalid(format!(
                "ground sample distances {image_gsd_m} and {network_gsd_m} m/px: both must be positive"
            )));
        }
        let factor = image_gsd_m / network_gsd_m;
        if (factor - 1.0).abs() <= SAME_GSD {
            return Ok(None);
        }
        let side = |n: usize| ((n as f64 * factor).round() as usize).max(1);
        Ok(Some(Self {
            factor,
            image: size,
            network: (side(size.0), side(size.1)),
        }))
    }

    /// The measurements on the network's grid: each pixel's energy and driven length summed
    /// into the network pixel it falls in, lengths in network pixels.
    pub fn measurements(&self, m: &Measurements) -> Measurements {
        let (w, h) = self.network;
        let mut energy_length = Grid::filled(w, h, 0.0f64);
        let mut length = Grid::filled(w, h, 0.0f64);
        for p in m.points() {
            let x = ((p.x as f64 * self.factor) as usize).min(w - 1);
            let y = ((p.y as f64 * self.factor) as usize).min(h - 1);
            let l = f64::from(p.length_px) * self.factor;
            *energy_length.get_mut(x, y) += f64::from(p.e) * l;
            *length.get_mut(x, y) += l;
        }
        Measurements::from_sums(&energy_length, &length)
    }

    /// The image pixels (start, end) that network pixels `[start, start + n)` on one axis
    /// cover: `axis` 0 for columns, 1 for rows.
    fn image_span(&self, axis: usize, start: usize, n: usize) -> (usize, usize) {
        let limit = if axis == 0 {
            self.image.0
        } else {
            self.image.1
        };
        let at = |v: usize| ((v as f64 / self.factor).round() as usize).min(limit);
        let (a, b) = (at(start), at(start + n));
        // At least one image pixel, inside the image.
        let a = a.min(limit - 1);
        (a, b.max(a + 1))
    }

    /// The network-grid coordinate of image pixel `i`'s centre on one axis, clamped to the
    /// grid: the lower neighbour and the weight of the upper one.
    fn sample(&self, i: usize, network_len: usize) -> (usize, f32) {
        let v = ((i as f64 + 0.5) * self.factor - 0.5).clamp(0.0, (network_len - 1) as f64);
        let lower = v.floor() as usize;
        (lower, (v - lower as f64) as f32)
    }
}

/// Streams `method`'s map of a `size` image at `gsd_m` from `first_row` on, with its
/// uncertainty when `uncertain`: at the method's own GSD where it has one and `resample`
/// (the image's GSD is known, not assumed), else at the image's. Returns the GSD the method
/// saw the image at.
#[allow(clippy::too_many_arguments)]
pub fn stream_image<'a>(
    method: &'a dyn MapPredictor,
    size: (usize, usize),
    measurements: &Measurements,
    gsd_m: f64,
    resample: bool,
    first_row: usize,
    uncertain: bool,
    read: Box<ReadWindow<'a>>,
    progress: Box<dyn FnMut(usize, usize) + 'a>,
) -> Result<(Streamed<'a>, f64)> {
    let rescale = match method.gsd_m() {
        Some(network) if resample => Rescale::between(gsd_m, network, size)?.map(|r| (r, network)),
        _ => None,
    };
    Ok(match rescale {
        Some((r, network)) => {
            let s = stream_rescaled(
                method,
                r,
                measurements,
                network,
                first_row,
                uncertain,
                read,
                progress,
            )?;
            (s, network)
        }
        None => {
            let s = open(
                method,
                size,
                measurements,
                gsd_m,
                first_row,
                uncertain,
                read,
                progress,
            )?;
            (s, gsd_m)
        }
    })
}

/// Streams `method`'s map of the image at its own pixels, predicted at the network's GSD:
/// `read` reads the image, `first_row` is the image row the writer starts at.
#[allow(clippy::too_many_arguments)]
pub fn stream_rescaled<'a>(
    method: &'a dyn MapPredictor,
    rescale: Rescale,
    measurements: &Measurements,
    network_gsd_m: f64,
    first_row: usize,
    uncertain: bool,
    mut read: Box<ReadWindow<'a>>,
    progress: Box<dyn FnMut(usize, usize) + 'a>,
) -> Result<Streamed<'a>> {
    let coarse = rescale.measurements(measurements);
    let read_network: Box<ReadWindow<'a>> = Box::new(move |x0, y0, w, h| {
        let (ax, bx) = rescale.image_span(0, x0, w);
        let (ay, by) = rescale.image_span(1, y0, h);
        let window = read(ax, ay, bx - ax, by - ay)?;
        Ok(resize(&window, w as u32, h as u32, FilterType::Triangle))
    });
    let (_, network_h) = rescale.network;
    let first_network_row = rescale.sample(first_row, network_h).0;
    let inner = open(
        method,
        rescale.network,
        &coarse,
        network_gsd_m,
        first_network_row,
        uncertain,
        read_network,
        progress,
    )?;
    let mut rows = Upsampler {
        rescale,
        inner: inner.fill,
        next: first_network_row,
        uncertain,
        held: VecDeque::new(),
    };
    let detail = serde_json::json!({
        "network": inner.detail,
        "resampled": {
            "factor": rescale.factor,
            "network_size": [rescale.network.0, rescale.network.1],
        },
    });
    let fill: MapRows<'a> = Box::new(move |y0, band, u| rows.fill(y0, band, u));
    Ok(Streamed {
        fill,
        work: inner.work,
        detail,
    })
}

/// `method`'s stream from `first_row`, with its uncertainty when `uncertain`.
#[allow(clippy::too_many_arguments)]
fn open<'a>(
    method: &'a dyn MapPredictor,
    size: (usize, usize),
    measurements: &Measurements,
    gsd_m: f64,
    first_row: usize,
    uncertain: bool,
    read: Box<ReadWindow<'a>>,
    progress: Box<dyn FnMut(usize, usize) + 'a>,
) -> Result<Streamed<'a>> {
    if uncertain {
        method.stream_uncertain_from(size, measurements, gsd_m, first_row, read, progress)
    } else {
        method.stream_from(size, measurements, gsd_m, first_row, read, progress)
    }
}

/// One row of the network's map and, where asked, its uncertainty.
struct NetworkRow {
    index: usize,
    e: Vec<f32>,
    spread: Vec<f32>,
    untraversable: Vec<f32>,
}

/// Image rows interpolated from the network's rows, pulled from the inner stream in order and
/// kept only while an image row still needs them.
struct Upsampler<'a> {
    rescale: Rescale,
    inner: MapRows<'a>,
    /// The next network row the inner stream gives.
    next: usize,
    uncertain: bool,
    held: VecDeque<NetworkRow>,
}

impl Upsampler<'_> {
    fn fill(
        &mut self,
        y0: usize,
        band: &mut [f32],
        mut u: Option<UncertainRows<'_>>,
    ) -> Result<()> {
        let (w, _) = self.rescale.image;
        let (nw, nh) = self.rescale.network;
        let columns: Vec<(usize, f32)> = (0..w).map(|x| self.rescale.sample(x, nw)).collect();
        for (r, row) in band.chunks_mut(w).enumerate() {
            let (lower, t) = self.rescale.sample(y0 + r, nh);
            let upper = (lower + 1).min(nh - 1);
            self.pull_through(upper)?;
            while self.held.front().is_some_and(|h| h.index < lower) {
                self.held.pop_front();
            }
            let find = |i: usize| self.held.iter().find(|h| h.index == i);
            let (a, b) = match (find(lower), find(upper)) {
                (Some(a), Some(b)) => (a, b),
                _ => {
                    return Err(PipelineError::Invalid(format!(
                        "rows out of order: image row {} needs network rows {lower}-{upper}",
                        y0 + r
                    )));
                }
            };
            let lerp = |pick: fn(&NetworkRow) -> &Vec<f32>, out: &mut [f32]| {
                for (o, &(x, s)) in out.iter_mut().zip(&columns) {
                    let x1 = (x + 1).min(nw - 1);
                    let top = pick(a)[x] * (1.0 - s) + pick(a)[x1] * s;
                    let bottom = pick(b)[x] * (1.0 - s) + pick(b)[x1] * s;
                    *o = top * (1.0 - t) + bottom * t;
                    if o.is_nan() {
                        // Next to an untraversable (NaN) pixel: the nearest one decides, so
                        // blocked ground does not grow by a pixel at every resampling.
                        let row = if t < 0.5 { a } else { b };
                        *o = pick(row)[if s < 0.5 { x } else { x1 }];
                    }
                }
            };
            lerp(|n| &n.e, row);
            if let Some(u) = u.as_mut() {
                let at = r * w..(r + 1) * w;
                lerp(|n| &n.spread, &mut u.spread[at.clone()]);
                lerp(|n| &n.untraversable, &mut u.untraversable[at]);
            }
        }
        Ok(())
    }

    /// Pulls network rows from the inner stream until row `last` is held.
    fn pull_through(&mut self, last: usize) -> Result<()> {
        let (nw, _) = self.rescale.network;
        while self.next <= last {
            let mut row = NetworkRow {
                index: self.next,
                e: vec![0.0; nw],
                spread: vec![0.0; if self.uncertain { nw } else { 0 }],
                untraversable: vec![0.0; if self.uncertain { nw } else { 0 }],
            };
            let u = self.uncertain.then(|| UncertainRows {
                spread: &mut row.spread,
                untraversable: &mut row.untraversable,
            });
            (self.inner)(self.next, &mut row.e, u)?;
            self.held.push_back(row);
            self.next += 1;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measured::Measured;
    use energymap_data::Measurement;
    use energymap_grid::EnergyMap;
    use image::RgbImage;
    use std::cell::RefCell;

    /// A method whose map is e = 1 + x + 10 y on whatever grid it is asked for, and which
    /// checks the windows it reads have the size it asked for.
    struct Ramp {
        reads: RefCell<Vec<(usize, usize)>>,
        /// A network column called untraversable (NaN).
        blocked: Option<usize>,
    }

    impl MapPredictor for Ramp {
        fn name(&self) -> &'static str {
            "ramp"
        }

        fn predict(&self, _: &Measured, _: f64) -> Result<Vec<EnergyMap>> {
            unreachable!("only streamed")
        }

        fn stream<'a>(
            &'a self,
            size: (usize, usize),
            m: &Measurements,
            gsd_m: f64,
            read: Box<ReadWindow<'a>>,
            progress: Box<dyn FnMut(usize, usize) + 'a>,
        ) -> Result<Streamed<'a>> {
            self.stream_from(size, m, gsd_m, 0, read, progress)
        }

        fn stream_from<'a>(
            &'a self,
            (w, _): (usize, usize),
            _: &Measurements,
            _: f64,
            first_row: usize,
            mut read: Box<ReadWindow<'a>>,
            _: Box<dyn FnMut(usize, usize) + 'a>,
        ) -> Result<Streamed<'a>> {
            let mut next = first_row;
            let fill: MapRows<'a> = Box::new(move |y0, rows, _| {
                assert_eq!(y0, next, "rows pulled out of order");
                let window = read(0, y0, w, rows.len() / w).expect("a window");
                self.reads
                    .borrow_mut()
                    .push(window.dimensions().into_usize());
                for (i, e) in rows.iter_mut().enumerate() {
                    *e = 1.0 + (i % w) as f32 + 10.0 * (y0 + i / w) as f32;
                    if self.blocked == Some(i % w) {
                        *e = f32::NAN;
                    }
                }
                next += rows.len() / w;
                Ok(())
            });
            Ok(Streamed {
                fill,
                work: 1,
                detail: serde_json::Value::Null,
            })
        }
    }

    trait IntoUsize {
        fn into_usize(self) -> (usize, usize);
    }

    impl IntoUsize for (u32, u32) {
        fn into_usize(self) -> (usize, usize) {
            (self.0 as usize, self.1 as usize)
        }
    }

    fn image_reader<'a>(size: (usize, usize)) -> Box<ReadWindow<'a>> {
        Box::new(move |x0, y0, w, h| {
            assert!(
                x0 + w <= size.0 && y0 + h <= size.1 && w > 0 && h > 0,
                "window {x0},{y0} {w}x{h}"
            );
            Ok(RgbImage::new(w as u32, h as u32))
        })
    }

    fn map_of(rescale: Rescale, first_row: usize, ramp: &Ramp) -> Vec<f32> {
        let (w, h) = rescale.image;
        let m = Measurements::new(w, h, vec![]).unwrap();
        let mut s = stream_rescaled(
            ramp,
            rescale,
            &m,
            0.1,
            first_row,
            false,
            image_reader(rescale.image),
            Box::new(|_, _| {}),
        )
        .unwrap();
        let mut out = vec![0.0; w * (h - first_row)];
        // Pulled in uneven bands, as a writer does.
        let mut y = first_row;
        for band in out.chunks_mut(3 * w) {
            (s.fill)(y, band, None).unwrap();
            y += band.len() / w;
        }
        out
    }

    #[test]
    fn the_map_is_the_networks_interpolated_at_each_image_pixel_centre() {
        // A 2 cm/px image for a 5 cm/px network: 0.4 network pixels per image pixel.
        let rescale = Rescale::between(0.02, 0.05, (23, 17)).unwrap().unwrap();
        assert_eq!(rescale.network, (9, 7));
        let ramp = Ramp {
            reads: RefCell::new(vec![]),
            blocked: None,
        };
        let map = map_of(rescale, 0, &ramp);
        let (nw, nh) = (9.0f64, 7.0f64);
        for y in 0..17 {
            for x in 0..23 {
                let u = ((x as f64 + 0.5) * 0.4 - 0.5).clamp(0.0, nw - 1.0);
                let v = ((y as f64 + 0.5) * 0.4 - 0.5).clamp(0.0, nh - 1.0);
                let want = 1.0 + u + 10.0 * v;
                let got = f64::from(map[y * 23 + x]);
                assert!((got - want).abs() < 1e-3, "({x}, {y}): {got} vs {want}");
            }
        }
        // Each network row was read once, through a window the size it asked for.
        assert_eq!(ramp.reads.borrow().len(), 7);
        assert!(ramp.reads.borrow().iter().all(|&r| r == (9, 1)));
    }

    #[test]
    fn a_piece_from_a_later_row_equals_those_rows_of_the_whole() {
        // A coarse image (0.3 m/px) for a 0.1 m/px network.
        let rescale = Rescale::between(0.3, 0.1, (8, 10)).unwrap().unwrap();
        assert_eq!(rescale.network, (24, 30));
        let whole = map_of(
            rescale,
            0,
            &Ramp {
                reads: RefCell::new(vec![]),
                blocked: None,
            },
        );
        let piece = map_of(
            rescale,
            4,
            &Ramp {
                reads: RefCell::new(vec![]),
                blocked: None,
            },
        );
        assert_eq!(&whole[4 * 8..], &piece[..]);
    }

    /// Untraversable (NaN) network pixels stay as large as they were: an image pixel is NaN
    /// only where its nearest network pixel is.
    #[test]
    fn blocked_ground_does_not_grow_when_resampled() {
        let rescale = Rescale::between(0.05, 0.1, (20, 6)).unwrap().unwrap();
        let ramp = Ramp {
            reads: RefCell::new(vec![]),
            blocked: Some(4),
        };
        let map = map_of(rescale, 0, &ramp);
        for (x, e) in map.iter().take(20).enumerate() {
            // Image column x's centre on the network grid: (x + 0.5) / 2 - 0.5.
            let nearest = (((x as f64 + 0.5) * 0.5 - 0.5).max(0.0) + 0.5).floor() as usize;
            assert_eq!(e.is_nan(), nearest == 4, "column {x}: {e}");
        }
    }

    #[test]
    fn measurements_keep_their_energy_and_length_on_the_network_grid() {
        let points = vec![
            Measurement {
                x: 0,
                y: 0,
                e: 100.0,
                length_px: 1.0,
            },
            Measurement {
                x: 1,
                y: 0,
                e: 200.0,
                length_px: 1.0,
            },
            Measurement {
                x: 9,
                y: 4,
                e: 150.0,
                length_px: 2.0,
            },
        ];
        let m = Measurements::new(10, 5, points).unwrap();
        let rescale = Rescale::between(0.05, 0.1, (10, 5)).unwrap().unwrap();
        let coarse = rescale.measurements(&m);
        assert_eq!((coarse.width(), coarse.height()), (5, 3));
        let p = coarse.points();
        assert_eq!(p.len(), 2);
        assert_eq!((p[0].x, p[0].y, p[0].e, p[0].length_px), (0, 0, 150.0, 1.0));
        assert_eq!((p[1].x, p[1].y, p[1].e, p[1].length_px), (4, 2, 150.0, 1.0));
    }

    #[test]
    fn equal_gsds_need_no_resampling_and_bad_ones_are_refused() {
        assert_eq!(Rescale::between(0.1, 0.101, (10, 10)).unwrap(), None);
        assert!(Rescale::between(0.0, 0.1, (10, 10)).is_err());
        assert!(Rescale::between(0.1, f64::NAN, (10, 10)).is_err());
    }
}
