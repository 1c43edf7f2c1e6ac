//! Figures for people: energy maps with a colour bar in J/m, titled panels, line charts and
//! histograms with axes, units and legends. Drawn with plotters into memory and returned as
//! images, so callers compose panels and write files atomically (`energymap_formats::io`).

pub mod viz;

use image::RgbImage;
use plotters::coord::Shift;
use plotters::prelude::*;
use viz::viridis;

/// Why a figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// plotters failed to draw part of a figure.
    #[error("drawing {what}: {message}")]
    Draw {
        /// The part: "title", "colour bar", or the chart's title.
        what: String,
        /// plotters' error.
        message: String,
    },
    /// A chart or histogram has no finite value to draw (on a log axis, no positive one);
    /// holds its title.
    #[error("{0}: nothing to plot")]
    Empty(String),
}

/// The font family of every text: plotters' rasteriser drops glyphs with a negative side
/// bearing (DejaVu Sans loses "J", DejaVu Serif "j"); monospace glyphs have none.
const FONT: &str = "monospace";

/// A figure or why it could not be drawn.
pub type Result<T, E = PlotError> = std::result::Result<T, E>;

/// One line (or set of markers) of a chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Its legend entry.
    pub name: String,
    /// (x, y) in the axes' units; non-finite points (and y <= 0 on a log axis) are skipped.
    pub points: Vec<(f64, f64)>,
    /// Markers instead of a line.
    pub markers: bool,
}

/// A chart of lines over shared axes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LineChart {
    /// Caption above the axes; also names the chart in errors.
    pub title: String,
    /// Description of the x axis, with its unit.
    pub x_label: String,
    /// Description of the y axis, with its unit (e.g. "e (J/m)").
    pub y_label: String,
    /// The lines, coloured in order from matplotlib's ten-colour tab10 palette.
    pub series: Vec<Series>,
    /// Dashed horizontal reference lines with their legend entries (a target error, say).
    pub reference_lines: Vec<(f64, String)>,
    /// Logarithmic y axis; points with y <= 0 are then left out.
    pub log_y: bool,
}

/// `picture` with a vertical colour bar on its right: viridis over `[lo, hi]`, ticks in the
/// unit named by `label` (e.g. "e (J/m)").
/// Pictures under 256 px are enlarged by a whole factor (nearest neighbour) to stay legible.
///
/// ```
/// use energymap_grid::Grid;
/// use energymap_plot::{viz::colour_map, with_colour_bar};
/// let map = Grid::from_fn(300, 200, |x, _| 100.0 + x as f32 / 2.0);
/// let picture = with_colour_bar(&colour_map(&map, 100.0, 250.0), 100.0, 250.0, "e (J/m)").unwrap();
/// assert!(picture.width() > 300 && picture.height() >= 200);
/// ```
pub fn with_colour_bar(picture: &RgbImage, lo: f32, hi: f32, label: &str) -> Result<RgbImage> {
    let side = picture.width().max(picture.height()).max(1);
    let enlarged;
    let picture = if side < 256 {
        let k = 256u32.div_ceil(side);
        enlarged = image::imageops::resize(
            picture,
            picture.width() * k,
            picture.height() * k,
            image::imageops::FilterType::Nearest,
        );
        &enlarged
    } else {
        picture
    };
    let h = picture.height().max(240);
    let font = (h / 28).clamp(12, 64);
    let w = (5 * font + 40).max(label.chars().count() as u32 * font * 6 / 10 + 8);
    let (lo, hi) = if hi > lo { (lo, hi) } else { (lo, lo + 1.0) };
    let bar = draw(w, h, "colour bar", |root| {
        let mut chart = ChartBuilder::on(&root)
            .caption(label, (FONT, font))
            .margin_top(font / 2)
            .margin_bottom(font / 2)
            .margin_right(font / 3)
            .y_label_area_size(3 * font)
            .build_cartesian_2d(0f32..1f32, lo..hi)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .disable_x_axis()
            .y_labels(6)
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style((FONT, font))
            .axis_desc_style((FONT, font))
            .draw()
            .map_err(err)?;
        let steps = 256;
        chart
            .draw_series((0..steps).map(|i| {
                let a = lo + (hi - lo) * i as f32 / steps as f32;
                let b = lo + (hi - lo) * (i + 1) as f32 / steps as f32;
                let c = viridis((a + b) / 2.0, lo, hi).0;
                Rectangle::new([(0.0, a), (1.0, b)], RGBColor(c[0], c[1], c[2]).filled())
            }))
            .map_err(err)?;
        Ok(())
    })?;
    let mut out = RgbImage::from_pixel(picture.width() + w, h, image::Rgb([255, 255, 255]));
    image::imageops::replace(&mut out, picture, 0, ((h - picture.height()) / 2) as i64);
    image::imageops::replace(&mut out, &bar, picture.width() as i64, 0);
    Ok(out)
}

/// `picture` with `title` above it.
pub fn titled(picture: &RgbImage, title: &str) -> Result<RgbImage> {
    // Small enough for the title to fit the picture's width (monospace: 0.6 em a glyph).
    let chars = title.chars().count().max(1) as u32;
    // From the height, so panels of one row (one with a colour bar, wider) get one size.
    let font = (picture.height().min(picture.width()) / 16)
        .min(5 * picture.width() / (3 * chars))
        .clamp(10, 40);
    let strip = font + font / 2;
    let w = picture.width().max(8 * font);
    let head = draw(w, strip, "title", |root| {
        root.draw(&Text::new(
            title.to_string(),
            (4, (font / 4) as i32),
            (FONT, font).into_font().color(&BLACK),
        ))
        .map_err(err)
    })?;
    let mut out = RgbImage::from_pixel(w, strip + picture.height(), image::Rgb([255, 255, 255]));
    image::imageops::replace(&mut out, &head, 0, 0);
    image::imageops::replace(&mut out, picture, 0, strip as i64);
    Ok(out)
}

/// A line chart whose axes take `width` x `height` px, its legend in rows below them.
///
/// ```
/// use energymap_plot::{LineChart, Series, line_chart};
/// let chart = LineChart {
///     title: "Validation error".into(),
///     x_label: "step".into(),
///     y_label: "error (%)".into(),
///     series: vec![Series {
///         name: "early fusion".into(),
///         points: vec![(0.0, 20.0), (500.0, 4.0), (1000.0, 2.5)],
///         markers: false,
///     }],
///     reference_lines: vec![(2.0, "the reference's 2 %".into())],
///     log_y: false,
/// };
/// let picture = line_chart(&chart, 480, 320).unwrap();
/// // The legend sits below the axes, so the picture is taller than they are.
/// assert_eq!(picture.width(), 480);
/// assert!(picture.height() > 320);
/// ```
pub fn line_chart(chart: &LineChart, width: u32, height: u32) -> Result<RgbImage> {
    let all: Vec<(f64, f64)> = chart
        .series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(|(x, y)| x.is_finite() && y.is_finite() && (!chart.log_y || *y > 0.0))
        .collect();
    if all.is_empty() {
        return Err(PlotError::Empty(chart.title.clone()));
    }
    let (mut x0, mut x1, mut y0, mut y1) = all.iter().fold(
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
        |(a, b, c, d), &(x, y)| (a.min(x), b.max(x), c.min(y), d.max(y)),
    );
    for (y, _) in &chart.reference_lines {
        (y0, y1) = (y0.min(*y), y1.max(*y));
    }
    if x1 <= x0 {
        (x0, x1) = (x0 - 0.5, x1 + 0.5);
    }
    if chart.log_y {
        (y0, y1) = (y0 / 1.3, y1 * 1.3);
    } else {
        // A flat chart (every value 170, say) still gets an axis of distinct ticks.
        let flat = y1 - y0 <= 1e-6 * y1.abs().max(1.0);
        let pad = if flat {
            0.05 * y1.abs().max(1.0)
        } else {
            (y1 - y0) * 0.05
        };
        (y0, y1) = (y0 - pad, y1 + pad);
    }
    // The legend goes below the axes, never over the data: the picture grows by its rows, so
    // the axes keep the size asked for.
    let layout = legend_layout(chart, width);
    draw(width, height + layout.height, &chart.title, |root| {
        let (plot, key) = root.split_vertically(height);
        draw_legend(&key, chart, &layout)?;
        let mut b = ChartBuilder::on(&plot);
        b.caption(&chart.title, (FONT, 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(64);
        if chart.log_y {
            let mut c = b
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .map_err(err)?;
            c.configure_mesh()
                .x_desc(&chart.x_label)
                .y_desc(&chart.y_label)
                .x_label_formatter(&|v| tick(*v))
                .y_label_formatter(&|v| tick(*v))
                .light_line_style(RGBColor(238, 238, 238))
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 15))
                .draw()
                .map_err(err)?;
            draw_series(&mut c, chart, x0, x1)
        } else {
            let mut c = b.build_cartesian_2d(x0..x1, y0..y1).map_err(err)?;
            c.configure_mesh()
                .x_desc(&chart.x_label)
                .y_desc(&chart.y_label)
                .x_label_formatter(&|v| tick(*v))
                .y_label_formatter(&|v| tick(*v))
                .light_line_style(RGBColor(238, 238, 238))
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 15))
                .draw()
                .map_err(err)?;
            draw_series(&mut c, chart, x0, x1)
        }
    })
}

/// An axis label: three significant digits without trailing zeros (log axes pick values like
/// 0.30000000000000004).
fn tick(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let decimals = (2 - v.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// A histogram of `values` in `bins` equal bins, with the median marked.
pub fn histogram(
    title: &str,
    x_label: &str,
    values: &[f64],
    bins: usize,
    width: u32,
    height: u32,
) -> Result<RgbImage> {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return Err(PlotError::Empty(title.into()));
    }
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, hi + 0.5)
    };
    let bins = bins.max(1);
    let bw = (hi - lo) / bins as f64;
    let mut counts = vec![0u32; bins];
    for x in &v {
        counts[(((x - lo) / bw) as usize).min(bins - 1)] += 1;
    }
    let top = *counts.iter().max().unwrap_or(&1) as f64 * 1.1;
    let mut sorted = v.clone();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let median = if n % 2 == 1 {
        sorted[n / 2]
    } else {
        (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0
    };
    draw(width, height, title, |root| {
        let mut c = ChartBuilder::on(&root)
            .caption(title, (FONT, 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(lo..hi, 0f64..top)
            .map_err(err)?;
        // What a legend box would say, under the axis: a box inside the axes hides bars.
        let x_desc = format!(
            "{x_label}  ({} cases; dashed: the median, {median:.2})",
            v.len()
        );
        c.configure_mesh()
            .x_desc(x_desc)
            .y_desc("count")
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .light_line_style(RGBColor(238, 238, 238))
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 15))
            .draw()
            .map_err(err)?;
        c.draw_series(counts.iter().enumerate().map(|(i, &n)| {
            let a = lo + i as f64 * bw;
            Rectangle::new([(a, 0.0), (a + bw, n as f64)], BLUE.mix(0.6).filled())
        }))
        .map_err(err)?;
        c.draw_series(DashedLineSeries::new(
            [(median, 0.0), (median, top)],
            6,
            4,
            RED.stroke_width(2),
        ))
        .map_err(err)?;
        Ok(())
    })
}

/// Matplotlib's tab10: ten colours told apart also in print, so a chart of up to ten series
/// repeats none.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn draw_series<'a, DB, CT>(
    c: &mut ChartContext<'a, DB, CT>,
    chart: &LineChart,
    x0: f64,
    x1: f64,
) -> std::result::Result<(), String>
where
    DB: DrawingBackend + 'a,
    CT: plotters::coord::CoordTranslate<From = (f64, f64)>,
{
    let lines = chart.series.iter().filter(|s| !s.markers).count();
    let mut drawn = 0;
    for (i, s) in chart.series.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite() && (!chart.log_y || *y > 0.0))
            .collect();
        if s.markers {
            c.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                .map_err(err)?;
        } else {
            // Each line a little narrower than the ones before it, which it is drawn over: two
            // series that coincide (a path planned the same on both maps) both stay visible.
            let after = (lines - drawn - 1).min(2) as u32;
            drawn += 1;
            c.draw_series(LineSeries::new(pts, colour.stroke_width(2 + 2 * after)))
                .map_err(err)?;
        }
    }
    for (y, _) in &chart.reference_lines {
        c.draw_series(DashedLineSeries::new(
            [(x0, *y), (x1, *y)],
            8,
            5,
            BLACK.stroke_width(1),
        ))
        .map_err(err)?;
    }
    Ok(())
}

/// Where the legend's entries go: in one or two columns of `column` px, `height` px in all.
struct LegendLayout {
    columns: usize,
    column: u32,
    height: u32,
}

/// Legend rows height.
const LEGEND_ROW: u32 = 22;

fn legend_layout(chart: &LineChart, width: u32) -> LegendLayout {
    let names = chart
        .series
        .iter()
        .map(|s| s.name.chars().count())
        .chain(chart.reference_lines.iter().map(|(_, n)| n.chars().count()));
    let (count, longest) = names.fold((0usize, 0usize), |(n, l), c| (n + 1, l.max(c)));
    if count == 0 {
        return LegendLayout {
            columns: 1,
            column: width,
            height: 0,
        };
    }
    // Monospace at 14 px is about 9 px a character, after a 40 px line sample.
    let column = longest as u32 * 9 + 48;
    let columns = if count > 1 && 2 * column + 64 <= width {
        2
    } else {
        1
    };
    let rows = count.div_ceil(columns) as u32;
    LegendLayout {
        columns,
        column,
        height: rows * LEGEND_ROW + 12,
    }
}

/// The legend in its own area under the axes: a line of each series' colour (dashed black
/// for reference lines) and its name, row by row.
fn draw_legend(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    chart: &LineChart,
    layout: &LegendLayout,
) -> std::result::Result<(), String> {
    let entries = chart
        .series
        .iter()
        .enumerate()
        .map(|(i, s)| (s.name.as_str(), PALETTE[i % PALETTE.len()], false))
        .chain(
            chart
                .reference_lines
                .iter()
                .map(|(_, n)| (n.as_str(), BLACK, true)),
        );
    let style = TextStyle::from((FONT, 14).into_font()).color(&BLACK);
    for (k, (name, colour, dashed)) in entries.enumerate() {
        let (row, col) = (k / layout.columns, k % layout.columns);
        let x = 64 + (col as u32 * layout.column) as i32;
        let y = (row as u32 * LEGEND_ROW + LEGEND_ROW / 2 + 4) as i32;
        let line = |from: i32, to: i32, width: u32| {
            PathElement::new([(x + from, y), (x + to, y)], colour.stroke_width(width))
        };
        if dashed {
            area.draw(&line(0, 8, 1)).map_err(err)?;
            area.draw(&line(14, 22, 1)).map_err(err)?;
        } else {
            area.draw(&line(0, 22, 3)).map_err(err)?;
        }
        area.draw(&Text::new(name.to_string(), (x + 30, y - 8), style.clone()))
            .map_err(err)?;
    }
    Ok(())
}

/// Runs `f` on a white `w` x `h` canvas and returns the picture.
fn draw(
    w: u32,
    h: u32,
    what: &str,
    f: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> std::result::Result<(), String>,
) -> Result<RgbImage> {
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let fail = |message: String| PlotError::Draw {
            what: what.into(),
            message,
        };
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        f(root.clone()).map_err(fail)?;
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    Ok(RgbImage::from_raw(w, h, buf).expect("buffer of w x h x 3"))
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seven_series_get_seven_colours_and_a_legend_below_the_axes() {
        let series: Vec<Series> = (0..7)
            .map(|i| Series {
                name: format!("series {i}"),
                points: vec![(0.0, i as f64), (1.0, i as f64 + 1.0)],
                markers: false,
            })
            .collect();
        let chart = LineChart {
            title: "t".into(),
            series,
            ..LineChart::default()
        };
        let img = line_chart(&chart, 700, 300).unwrap();
        // Two columns of four rows below the 300 px of axes.
        assert_eq!(img.height(), 300 + 4 * LEGEND_ROW + 12);
        for colour in &PALETTE[..7] {
            let c = [colour.0, colour.1, colour.2];
            let in_legend =
                (0..700).any(|x| (300..img.height()).any(|y| img.get_pixel(x, y).0 == c));
            assert!(in_legend, "{c:?} has no legend entry below the axes");
        }
        // A flat series still gets distinct ticks: its axis spans more than rounding.
        let flat = LineChart {
            series: vec![Series {
                name: "flat".into(),
                points: vec![(0.0, 170.0), (5.0, 170.0)],
                markers: false,
            }],
            ..LineChart::default()
        };
        assert!(line_chart(&flat, 400, 300).is_ok());
    }

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick(0.30000000000000004), "0.3");
        assert_eq!(tick(30.0), "30");
        assert_eq!(tick(1234.4), "1234");
        assert_eq!(tick(0.0125), "0.0125");
        assert_eq!(tick(-2.5), "-2.5");
        assert_eq!(tick(0.0), "0");
    }

    #[test]
    fn colour_bar_keeps_the_picture_and_adds_a_scale() {
        let pic = RgbImage::from_pixel(64, 300, image::Rgb([1, 2, 3]));
        let small = with_colour_bar(&RgbImage::new(64, 32), 0.0, 1.0, "e").unwrap();
        assert!(small.width() > 256 && small.height() >= 128);
        let out = with_colour_bar(&pic, 100.0, 250.0, "e (J/m)").unwrap();
        assert_eq!(out.height(), 300);
        assert!(out.width() > 64);
        assert_eq!(out.get_pixel(10, 10).0, [1, 2, 3]);
        // The bar's colours span viridis: dark at the bottom, yellow at the top.
        let col: Vec<[u8; 3]> = (0..300)
            .map(|y| out.get_pixel(out.width() - 10, y).0)
            .collect();
        assert!(col.iter().any(|c| c[0] > 200 && c[1] > 200 && c[2] < 100));
        assert!(col.iter().any(|c| c[0] < 90 && c[1] < 40 && c[2] > 60));
    }

    #[test]
    fn charts_draw_and_refuse_empty_data() {
        let chart = LineChart {
            title: "learning curve".into(),
            x_label: "step".into(),
            y_label: "error".into(),
            series: vec![Series {
                name: "val".into(),
                points: vec![(0.0, 0.5), (10.0, 0.1), (20.0, 0.05)],
                markers: false,
            }],
            reference_lines: vec![(0.02, "2 %".into())],
            log_y: true,
        };
        let img = line_chart(&chart, 400, 300).unwrap();
        // The axes keep 400 x 300; the legend's one row (two entries side by side) is added.
        assert_eq!(img.dimensions(), (400, 300 + LEGEND_ROW + 12));
        assert!(img.pixels().any(|p| p.0 != [255, 255, 255]));
        let empty = LineChart {
            series: vec![],
            ..chart
        };
        assert!(matches!(
            line_chart(&empty, 100, 100),
            Err(PlotError::Empty(_))
        ));
        let h = histogram("savings", "%", &[1.0, 2.0, 2.5, 9.0], 4, 300, 200).unwrap();
        assert_eq!(h.dimensions(), (300, 200));
        assert!(titled(&h, "a title").unwrap().height() > 200);
    }
}
