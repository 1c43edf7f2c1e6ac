//! Pictures for checking data by eye: colour-mapped energy maps and measurements over images.

use energymap_data::measure::Measurements;
use energymap_grid::Grid;

/// The colour of value `v` on a `[lo, hi]` viridis scale.
pub fn viridis(v: f32, lo: f32, hi: f32) -> image::Rgb<u8> {
    let t = if hi > lo {
        ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        0.5
    };
    let c = colorous::VIRIDIS.eval_continuous(t as f64);
    image::Rgb([c.r, c.g, c.b])
}

/// Smallest and largest finite value, for a colour scale; `None` when there is none.
pub fn value_range(values: impl IntoIterator<Item = f32>) -> Option<(f32, f32)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |r, v| {
            Some(r.map_or((v, v), |(l, h): (f32, f32)| (l.min(v), h.max(v))))
        })
}

/// An energy map in colour (viridis over `[lo, hi]` J/m); NaN pixels are dark grey. The scale
/// is read from a table of [`LEVELS`] colours, since evaluating the spline per pixel took as
/// long as a planner search on a large map.
pub fn colour_map(map: &Grid<f32>, lo: f32, hi: f32) -> image::RgbImage {
    let table: Vec<image::Rgb<u8>> = (0..LEVELS)
        .map(|k| {
            let c = colorous::VIRIDIS.eval_continuous(k as f64 / (LEVELS - 1) as f64);
            image::Rgb([c.r, c.g, c.b])
        })
        .collect();
    let scale = if hi > lo {
        (LEVELS - 1) as f32 / (hi - lo)
    } else {
        0.0
    };
    let middle = if hi > lo {
        0.0
    } else {
        0.5 * (LEVELS - 1) as f32
    };
    image::RgbImage::from_fn(map.width() as u32, map.height() as u32, |x, y| {
        let v = *map.get(x as usize, y as usize);
        if v.is_finite() {
            let k = ((v - lo) * scale + middle)
                .round()
                .clamp(0.0, (LEVELS - 1) as f32);
            table[k as usize]
        } else {
            image::Rgb([40, 40, 40])
        }
    })
}

/// Colours of [`colour_map`]'s scale: finer than a u8 channel's steps along viridis.
pub const LEVELS: usize = 1024;

/// The image dimmed to grey with the measured pixels drawn in colour (viridis over
/// `[lo, hi]`), each enlarged to `dot` x `dot` pixels so one-pixel transects stay visible.
pub fn overlay_measurements(
    rgb: &image::RgbImage,
    measurements: &Measurements,
    lo: f32,
    hi: f32,
    dot: u32,
) -> image::RgbImage {
    let mut out = image::RgbImage::from_fn(rgb.width(), rgb.height(), |x, y| {
        let p = rgb.get_pixel(x, y).0;
        let g = (0.3 * p[0] as f32 + 0.59 * p[1] as f32 + 0.11 * p[2] as f32) * 0.55;
        image::Rgb([g as u8; 3])
    });
    let r = dot.max(1) as i64 / 2;
    for p in measurements.points() {
        let c = viridis(p.e, lo, hi);
        for dy in -r..=r.max(dot as i64 - 1 - r) {
            for dx in -r..=r.max(dot as i64 - 1 - r) {
                let (x, y) = (p.x as i64 + dx, p.y as i64 + dy);
                if x >= 0 && y >= 0 && x < rgb.width() as i64 && y < rgb.height() as i64 {
                    out.put_pixel(x as u32, y as u32, c);
                }
            }
        }
    }
    out
}

/// Images side by side with a `gap`-pixel white margin, top-aligned.
pub fn side_by_side(images: &[image::RgbImage], gap: u32) -> image::RgbImage {
    let w =
        images.iter().map(|i| i.width()).sum::<u32>() + gap * images.len().saturating_sub(1) as u32;
    let h = images.iter().map(|i| i.height()).max().unwrap_or(0);
    let mut out = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    let mut x = 0;
    for img in images {
        image::imageops::replace(&mut out, img, x as i64, 0);
        x += img.width() + gap;
    }
    out
}

/// Images stacked vertically with a `gap`-pixel white margin, left-aligned.
pub fn stacked(images: &[image::RgbImage], gap: u32) -> image::RgbImage {
    let h = images.iter().map(|i| i.height()).sum::<u32>()
        + gap * images.len().saturating_sub(1) as u32;
    let w = images.iter().map(|i| i.width()).max().unwrap_or(0);
    let mut out = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    let mut y = 0;
    for img in images {
        image::imageops::replace(&mut out, img, 0, y as i64);
        y += img.height() + gap;
    }
    out
}
