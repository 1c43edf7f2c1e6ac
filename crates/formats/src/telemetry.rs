//! Robot telemetry logs (CSV or Parquet, read with polars) turned into energy measurements:
//! integrate motor power V*I over time, divide by the distance driven, segment by segment.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use polars::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::table::{f64_column, read_table};
use energymap_data::LogSample;
use energymap_data::measure::Measurements;

/// Column names of a log.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TelemetryColumns {
    /// Time stamps, in [`TelemetryConfig::time_unit`], strictly increasing.
    pub time: String,
    /// Position rightwards from the image's left edge in [`TelemetryConfig::unit`] (or a map
    /// x, for [`Telemetry::reproject`]).
    pub x: String,
    /// Position downwards from the image's top edge in [`TelemetryConfig::unit`] (or a map y,
    /// for [`Telemetry::reproject`]).
    pub y: String,
    /// Battery voltage (V).
    pub voltage: String,
    /// Battery current (A), with the sign of [`TelemetryConfig::current_sign`].
    pub current: String,
}

impl Default for TelemetryColumns {
    fn default() -> Self {
        Self {
            time: "time".into(),
            x: "x".into(),
            y: "y".into(),
            voltage: "voltage".into(),
            current: "current".into(),
        }
    }
}

/// Unit of the logged positions, in the image frame (x right, y down, origin top-left).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PositionUnit {
    /// Metres from the image's top-left corner, turned into pixels by
    /// [`TelemetryConfig::gsd_m`].
    Metres,
    /// Pixels, taken as logged (also the unit for positions to be reprojected afterwards).
    Pixels,
}

/// The sign the logged current has while the motors draw power: battery management systems
/// often log discharge as negative.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CurrentSign {
    /// Current drawn by the motors is logged positive (the default).
    #[default]
    DrawPositive,
    /// Current drawn is logged negative, as many battery management systems log discharge;
    /// flipped on reading.
    DrawNegative,
}

impl CurrentSign {
    /// What a logged current is multiplied by to count the draw as positive.
    pub fn factor(self) -> f64 {
        match self {
            CurrentSign::DrawPositive => 1.0,
            CurrentSign::DrawNegative => -1.0,
        }
    }
}

/// Unit of the logged time stamps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeUnit {
    /// Seconds (the default).
    #[default]
    S,
    /// Milliseconds.
    Ms,
    /// Microseconds.
    Us,
    /// Nanoseconds.
    Ns,
}

impl TimeUnit {
    /// Seconds per unit.
    pub fn seconds(self) -> f64 {
        match self {
            TimeUnit::S => 1.0,
            TimeUnit::Ms => 1e-3,
            TimeUnit::Us => 1e-6,
            TimeUnit::Ns => 1e-9,
        }
    }
}

/// The sample rates a robot's power logger plausibly runs at: the median interval between
/// samples must lie within these (s). Outside, the time unit is almost surely wrong (a
/// nanosecond log read as seconds logs once every few years) and every J/m would be off by
/// factors of a thousand.
pub const PLAUSIBLE_INTERVAL_S: (f64, f64) = (1e-5, 60.0);

/// How to read a log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TelemetryConfig {
    /// Which columns hold the time, position, voltage and current.
    pub columns: TelemetryColumns,
    /// Unit of the x and y columns.
    pub unit: PositionUnit,
    /// Unit of the time column.
    #[serde(default)]
    pub time_unit: TimeUnit,
    /// Sign of the current while driving.
    #[serde(default)]
    pub current_sign: CurrentSign,
    /// Ground sample distance of the image (m/px).
    pub gsd_m: f64,
    /// Drop segments where the robot did not move (their energy is not per metre of anything)
    /// instead of failing on them.
    pub skip_stationary: bool,
}

impl Default for TelemetryConfig {
    fn default() -> Self {
        Self {
            columns: TelemetryColumns::default(),
            unit: PositionUnit::Metres,
            time_unit: TimeUnit::S,
            current_sign: CurrentSign::DrawPositive,
            gsd_m: 0.1,
            skip_stationary: false,
        }
    }
}

/// The stretch between two consecutive samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// 1-based row of the segment's first sample.
    pub row: usize,
    /// Where it starts, (x, y) in pixels of the image.
    pub from_px: (f64, f64),
    /// Where it ends, (x, y) in pixels of the image.
    pub to_px: (f64, f64),
    /// Energy drawn (J): the trapezoidal integral of voltage times current over its time.
    pub energy_j: f64,
    /// Distance driven (m): the straight line between its samples, always positive.
    pub length_m: f64,
}

impl Segment {
    /// Unit-distance energy (J/m).
    pub fn e_j_per_m(&self) -> f64 {
        self.energy_j / self.length_m
    }
}

/// A validated log.
#[derive(Debug, Clone, PartialEq)]
pub struct Telemetry {
    /// The log's path, which errors name.
    pub source: PathBuf,
    /// The samples in log order: time in seconds, positions in pixels, current drawn positive.
    pub samples: Vec<LogSample>,
    /// Ground sample distance of the image (m/px), turning pixel lengths into metres.
    pub gsd_m: f64,
    /// Whether segments without movement are dropped (and counted) rather than refused.
    pub skip_stationary: bool,
}

/// What ingestion did with a log.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct IngestReport {
    /// Samples in the log.
    pub samples: usize,
    /// Moving segments measured.
    pub segments: usize,
    /// Segments dropped because the robot did not move (only with `skip_stationary`).
    pub stationary_segments: usize,
    /// Length of the measured segments (m), inside the image or not.
    pub distance_m: f64,
    /// Energy of the measured segments (J); over `distance_m`, the drive's mean J/m.
    pub energy_j: f64,
    /// Distance driven outside the image (not measured).
    pub outside_m: f64,
    /// Pixels of the image that got a measurement.
    pub measured_pixels: usize,
}

impl Telemetry {
    /// Reads a CSV or Parquet log and checks it.
    pub fn read(path: &Path, config: &TelemetryConfig) -> Result<Self> {
        check_gsd(config.gsd_m)?;
        let df = read_table(path)?;
        let c = &config.columns;
        let col = |name: &str| f64_column(&df, name, path);
        let (t, x, y, v, i) = (
            col(&c.time)?,
            col(&c.x)?,
            col(&c.y)?,
            col(&c.voltage)?,
            col(&c.current)?,
        );
        let to_px = match config.unit {
            PositionUnit::Metres => 1.0 / config.gsd_m,
            PositionUnit::Pixels => 1.0,
        };
        let samples = (0..t.len())
            .map(|k| LogSample {
                time_s: t[k] * config.time_unit.seconds(),
                x_px: x[k] * to_px,
                y_px: y[k] * to_px,
                voltage_v: v[k],
                current_a: i[k] * config.current_sign.factor(),
            })
            .collect();
        Self::from_samples(path, samples, config)
    }

    /// Checks samples: all finite, time strictly increasing, at least two of them.
    pub fn from_samples(
        source: &Path,
        samples: Vec<LogSample>,
        config: &TelemetryConfig,
    ) -> Result<Self> {
        if samples.len() < 2 {
            return Err(too_few_samples(source, samples.len()));
        }
        let c = &config.columns;
        let columns =
            [&c.time, &c.x, &c.y, &c.voltage, &c.current].map(|n| format!("column '{n}'"));
        let names = columns.each_ref().map(String::as_str);
        for (k, s) in samples.iter().enumerate() {
            let previous = k.checked_sub(1).map(|p| (&samples[p], "previous row"));
            check_sample(source, k + 1, s, previous, names)?;
        }
        check_sample_rate(source, &samples)?;
        Ok(Self {
            source: source.to_path_buf(),
            samples,
            gsd_m: config.gsd_m,
            skip_stationary: config.skip_stationary,
        })
    }

    /// Moves every sample's position through `to_px` (from map coordinates or longitude and
    /// latitude, say, read with [`PositionUnit::Pixels`] as they were logged), failing on the
    /// first the function cannot place, by its row.
    pub fn reproject(
        &mut self,
        mut to_px: impl FnMut(f64, f64) -> std::result::Result<(f64, f64), String>,
    ) -> Result<()> {
        for (k, s) in self.samples.iter_mut().enumerate() {
            let (x, y) = to_px(s.x_px, s.y_px).map_err(|message| Error::BadRow {
                path: self.source.clone(),
                row: k + 1,
                message,
            })?;
            if !(x.is_finite() && y.is_finite()) {
                return Err(Error::BadRow {
                    path: self.source.clone(),
                    row: k + 1,
                    message: format!(
                        "position ({}, {}) has no place on the image",
                        s.x_px, s.y_px
                    ),
                });
            }
            (s.x_px, s.y_px) = (x, y);
        }
        Ok(())
    }

    /// Energy (trapezoidal integral of V*I) and distance of each moving segment.
    pub fn segments(&self) -> Result<(Vec<Segment>, usize)> {
        let mut out = Vec::with_capacity(self.samples.len().saturating_sub(1));
        let mut stationary = 0;
        for (k, pair) in self.samples.windows(2).enumerate() {
            match segment_of(
                &self.source,
                (pair[0], pair[1]),
                k + 1,
                self.gsd_m,
                self.skip_stationary,
            )? {
                Some(s) => out.push(s),
                None => stationary += 1,
            }
        }
        if out.is_empty() {
            return Err(never_moved(&self.source));
        }
        Ok((out, stationary))
    }

    /// Per-pixel measurements for a `width` x `height` image: every segment's J/m spread over
    /// the pixels it crosses, weighted by the length inside each.
    pub fn to_measurements(
        &self,
        width: usize,
        height: usize,
    ) -> Result<(Measurements, IngestReport)> {
        let (segments, stationary) = self.segments()?;
        let mut raster = Raster::new(&self.source, width, height);
        for s in &segments {
            raster.add(s)?;
        }
        let report = IngestReport {
            samples: self.samples.len(),
            segments: segments.len(),
            stationary_segments: stationary,
            distance_m: segments.iter().map(|s| s.length_m).sum(),
            energy_j: segments.iter().map(|s| s.energy_j).sum(),
            ..IngestReport::default()
        };
        Ok(raster.finish(report, self.gsd_m))
    }
}

/// A log measured sample by sample as it streams past (from a recording too long to hold,
/// say): the same checks and the same arithmetic as [`Telemetry`], in the same order, so the
/// same samples give the same measurements to the last bit. Memory: an entry per pixel driven
/// over (never more than the image), however long the log.
pub struct StreamedDrive {
    source: PathBuf,
    gsd_m: f64,
    skip_stationary: bool,
    raster: Raster,
    last: Option<LogSample>,
    intervals: IntervalHistogram,
    /// Its distance and energy summed as [`Telemetry::to_measurements`] sums them: segment by
    /// segment, in order.
    report: IngestReport,
}

impl StreamedDrive {
    /// A drive over a `width` x `height` image; `source` names the log in errors.
    pub fn new(
        source: &Path,
        width: usize,
        height: usize,
        config: &TelemetryConfig,
    ) -> Result<Self> {
        check_gsd(config.gsd_m)?;
        Ok(Self {
            source: source.to_path_buf(),
            gsd_m: config.gsd_m,
            skip_stationary: config.skip_stationary,
            raster: Raster::new(source, width, height),
            last: None,
            intervals: IntervalHistogram::default(),
            report: IngestReport::default(),
        })
    }

    /// Adds the next sample (positions in pixels); `row` (1-based) names it in errors.
    pub fn push(&mut self, row: usize, s: LogSample) -> Result<()> {
        let previous = self.last.as_ref().map(|p| (p, "previous sample"));
        check_sample(&self.source, row, &s, previous, STREAM_NAMES)?;
        self.report.samples += 1;
        let Some(last) = self.last.replace(s) else {
            return Ok(());
        };
        self.intervals.add(s.time_s - last.time_s);
        match segment_of(
            &self.source,
            (last, s),
            row - 1,
            self.gsd_m,
            self.skip_stationary,
        )? {
            Some(segment) => {
                self.raster.add(&segment)?;
                self.report.segments += 1;
                self.report.distance_m += segment.length_m;
                self.report.energy_j += segment.energy_j;
            }
            None => self.report.stationary_segments += 1,
        }
        Ok(())
    }

    /// The measurements, once every sample is in.
    pub fn finish(self) -> Result<(Measurements, IngestReport)> {
        if self.report.samples < 2 {
            return Err(too_few_samples(&self.source, self.report.samples));
        }
        if let Some(median) = self.intervals.median() {
            check_median_interval(&self.source, median)?;
        }
        if self.report.segments == 0 {
            return Err(never_moved(&self.source));
        }
        Ok(self.raster.finish(self.report, self.gsd_m))
    }
}

/// The segment between two consecutive samples, `None` for a stationary one that is dropped.
fn segment_of(
    source: &Path,
    (a, b): (LogSample, LogSample),
    row: usize,
    gsd_m: f64,
    skip_stationary: bool,
) -> Result<Option<Segment>> {
    let power = 0.5 * (a.voltage_v * a.current_a + b.voltage_v * b.current_a);
    let energy_j = power * (b.time_s - a.time_s);
    let length_m = (b.x_px - a.x_px).hypot(b.y_px - a.y_px) * gsd_m;
    if length_m <= 0.0 {
        if skip_stationary {
            return Ok(None);
        }
        return Err(bad_row(
            source,
            row,
            format!(
                "zero distance between rows {row} and {}: the robot did not move, so \
                 energy per metre is undefined (allow stationary segments to drop them)",
                row + 1
            ),
        ));
    }
    if energy_j < 0.0 {
        return Err(bad_row(
            source,
            row,
            format!(
                "negative energy {energy_j} J between rows {row} and {}: the motors \
                 gave power back while driving, or the logger counts the current drawn \
                 as negative (read it with the current's sign flipped)",
                row + 1
            ),
        ));
    }
    Ok(Some(Segment {
        row,
        from_px: (a.x_px, a.y_px),
        to_px: (b.x_px, b.y_px),
        energy_j,
        length_m,
    }))
}

/// What [`StreamedDrive`] calls a sample's values in errors (a log names its columns).
const STREAM_NAMES: [&str; 5] = ["time", "x", "y", "voltage", "current"];

/// Refuses a sample with a value that is not finite (`names` in the order time, x, y,
/// voltage, current), or one whose time does not follow `previous`'s (named as given).
fn check_sample(
    source: &Path,
    row: usize,
    s: &LogSample,
    previous: Option<(&LogSample, &str)>,
    names: [&str; 5],
) -> Result<()> {
    let values = [s.time_s, s.x_px, s.y_px, s.voltage_v, s.current_a];
    if let Some((name, value)) = names.iter().zip(values).find(|(_, v)| !v.is_finite()) {
        return Err(bad_row(source, row, format!("{name} is {value}")));
    }
    match previous {
        Some((p, what)) if s.time_s <= p.time_s => Err(bad_row(
            source,
            row,
            format!(
                "time {} s does not increase ({what}: {} s)",
                s.time_s, p.time_s
            ),
        )),
        _ => Ok(()),
    }
}

fn too_few_samples(source: &Path, n: usize) -> Error {
    Error::Table {
        path: source.to_path_buf(),
        message: format!("a log needs at least 2 samples, found {n}"),
    }
}

fn bad_row(source: &Path, row: usize, message: String) -> Error {
    Error::BadRow {
        path: source.to_path_buf(),
        row,
        message,
    }
}

fn never_moved(source: &Path) -> Error {
    Error::Table {
        path: source.to_path_buf(),
        message: "the robot never moved: no segment has a positive distance".into(),
    }
}

fn check_gsd(gsd_m: f64) -> Result<()> {
    if gsd_m.is_finite() && gsd_m > 0.0 {
        return Ok(());
    }
    Err(energymap_data::Error::InvalidValue {
        what: "ground sample distance (m/px)".into(),
        value: gsd_m,
    }
    .into())
}

/// Length-weighted sums of J/m per pixel, segment by segment.
struct Raster {
    source: PathBuf,
    width: usize,
    height: usize,
    /// `e * length` and `length` summed per pixel crossed, keyed by (row, column) so that
    /// they come out row-major: memory and the final scan follow the drive, not the
    /// orthophoto (two dense planes of a 20,000 px image are 6.4 GB to allocate and read).
    sums: BTreeMap<(usize, usize), (f64, f64)>,
    outside_px: f64,
    /// A robot cannot cross more than the whole image between two log samples: a longer jump
    /// means wrong units or gsd, and would take unbounded work to rasterise.
    max_jump: f64,
}

impl Raster {
    fn new(source: &Path, width: usize, height: usize) -> Self {
        Self {
            source: source.to_path_buf(),
            width,
            height,
            sums: BTreeMap::new(),
            outside_px: 0.0,
            max_jump: 2.0 * (width + height) as f64 + 16.0,
        }
    }

    fn add(&mut self, s: &Segment) -> Result<()> {
        let e = s.e_j_per_m();
        let (dx, dy) = (s.to_px.0 - s.from_px.0, s.to_px.1 - s.from_px.1);
        let d = dx.hypot(dy);
        if d > self.max_jump {
            let (w, h) = (self.width, self.height);
            return Err(bad_row(
                &self.source,
                s.row,
                format!(
                    "position jumps {d:.0} px to the next row, more than the {w}x{h} \
                     image spans: check the position units and the ground sample distance"
                ),
            ));
        }
        // Quarter-pixel steps: the per-pixel length is exact to a fraction of a pixel.
        let n = (d * 4.0).ceil().max(1.0) as usize;
        let step = d / n as f64;
        for k in 0..n {
            let t = (k as f64 + 0.5) / n as f64;
            let (x, y) = (s.from_px.0 + t * dx, s.from_px.1 + t * dy);
            let (ix, iy) = (x.floor(), y.floor());
            if ix >= 0.0 && iy >= 0.0 && ix < self.width as f64 && iy < self.height as f64 {
                let (el, len) = self
                    .sums
                    .entry((iy as usize, ix as usize))
                    .or_insert((0.0, 0.0));
                *el += e * step;
                *len += step;
            } else {
                self.outside_px += step;
            }
        }
        Ok(())
    }

    /// The measurements, and `report` completed with what only the raster knows.
    fn finish(self, report: IngestReport, gsd_m: f64) -> (Measurements, IngestReport) {
        let m = Measurements::from_pixel_sums(
            self.width,
            self.height,
            self.sums.into_iter().map(|((y, x), sums)| ((x, y), sums)),
        );
        let report = IngestReport {
            outside_m: self.outside_px * gsd_m,
            measured_pixels: m.len(),
            ..report
        };
        (m, report)
    }
}

/// The median of a stream of sample intervals, to a sixteenth of a decade, in constant memory.
#[derive(Default)]
struct IntervalHistogram {
    counts: Vec<u64>,
    total: u64,
}

impl IntervalHistogram {
    /// Bins per decade, from 1 ns up.
    const PER_DECADE: f64 = 16.0;

    fn add(&mut self, dt_s: f64) {
        let bin = ((dt_s / 1e-9).log10().max(0.0) * Self::PER_DECADE) as usize;
        if self.counts.len() <= bin {
            self.counts.resize(bin + 1, 0);
        }
        self.counts[bin] += 1;
        self.total += 1;
    }

    /// The centre of the bin holding the median interval (s).
    fn median(&self) -> Option<f64> {
        let half = self.total / 2;
        let mut seen = 0;
        for (bin, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen > half {
                return Some(1e-9 * 10f64.powf((bin as f64 + 0.5) / Self::PER_DECADE));
            }
        }
        None
    }
}

/// Refuses a log whose median sample interval lies outside [`PLAUSIBLE_INTERVAL_S`].
fn check_sample_rate(source: &Path, samples: &[LogSample]) -> Result<()> {
    let mut dt: Vec<f64> = samples
        .windows(2)
        .map(|w| w[1].time_s - w[0].time_s)
        .collect();
    dt.sort_by(f64::total_cmp);
    check_median_interval(source, dt[dt.len() / 2])
}

fn check_median_interval(source: &Path, median: f64) -> Result<()> {
    let (lo, hi) = PLAUSIBLE_INTERVAL_S;
    if (lo..=hi).contains(&median) {
        return Ok(());
    }
    Err(Error::Table {
        path: source.to_path_buf(),
        message: format!(
            "samples are a median {median:.3e} s apart ({:.3e} Hz), outside the plausible \
             {lo:e} to {hi} s of a power logger: check the time unit (s, ms, us or ns)",
            1.0 / median
        ),
    })
}

/// Writes a log as CSV with the default columns (time s, x and y in metres at `gsd_m`,
/// voltage V, current A), atomically.
pub fn write_log_csv(path: &Path, samples: &[LogSample], gsd_m: f64) -> Result<()> {
    let col = |f: &dyn Fn(&LogSample) -> f64| samples.iter().map(f).collect::<Vec<f64>>();
    let mut df = df!(
        "time" => col(&|s| s.time_s),
        "x" => col(&|s| s.x_px * gsd_m),
        "y" => col(&|s| s.y_px * gsd_m),
        "voltage" => col(&|s| s.voltage_v),
        "current" => col(&|s| s.current_a),
    )
    .map_err(|e| Error::Table {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    crate::table::write_csv(path, &mut df)
}

#[cfg(test)]
mod tests {
    use super::*;
    use energymap_grid::Grid;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn straight_drive_at_constant_power() {
        let dir = tempfile::tempdir().unwrap();
        // 24 V * 5 A = 120 W at 0.5 m/s -> 240 J/m, along row 2 of a 0.1 m/px image.
        let mut csv = String::from("time,x,y,voltage,current\n");
        for k in 0..11 {
            csv.push_str(&format!(
                "{},{},0.25,24,5\n",
                k as f64 * 0.2,
                0.05 + k as f64 * 0.1
            ));
        }
        let p = write(dir.path(), "log.csv", &csv);
        let log = Telemetry::read(&p, &TelemetryConfig::default()).unwrap();
        let (m, r) = log.to_measurements(20, 5).unwrap();
        assert!((r.distance_m - 1.0).abs() < 1e-9 && (r.energy_j - 240.0).abs() < 1e-9);
        assert!(
            m.points()
                .iter()
                .all(|p| p.y == 2 && (p.e - 240.0).abs() < 1e-3)
        );
        // Half-pixel starts and ends: 0.5 px to 10.5 px touches 11 pixels.
        assert_eq!(m.len(), 11);
    }

    #[test]
    fn discharge_logged_negative_reads_with_the_sign_flipped_and_positions_reproject() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "bms.csv",
            "time,x,y,voltage,current\n0,100,200,24,-5\n1,101,200,24,-5\n",
        );
        let mut cfg = TelemetryConfig {
            unit: PositionUnit::Pixels,
            ..TelemetryConfig::default()
        };
        let e = Telemetry::read(&p, &cfg).unwrap().segments().unwrap_err();
        assert!(e.to_string().contains("sign"), "{e}");
        cfg.current_sign = CurrentSign::DrawNegative;
        let mut log = Telemetry::read(&p, &cfg).unwrap();
        let (seg, _) = log.segments().unwrap();
        assert!((seg[0].energy_j - 120.0).abs() < 1e-9);
        log.reproject(|x, y| Ok((x - 100.0, y - 195.0))).unwrap();
        assert_eq!((log.samples[1].x_px, log.samples[1].y_px), (1.0, 5.0));
        let e = log.reproject(|_, _| Err("off the map".into())).unwrap_err();
        assert!(e.to_string().contains("row 1: off the map"), "{e}");
    }

    #[test]
    fn bad_logs_name_the_row_or_column() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = TelemetryConfig::default();
        let err = |text: &str| {
            let p = write(dir.path(), "bad.csv", text);
            Telemetry::read(&p, &cfg)
                .and_then(|t| t.segments().map(|_| ()))
                .unwrap_err()
                .to_string()
        };
        let e = err("time,x,y,voltage\n0,0,0,1\n1,1,0,1\n");
        assert!(e.contains("'current'") && e.contains("bad.csv"), "{e}");
        let e = err("time,x,y,voltage,current\n0,0,0,1,1\n1,1,0,1,1\n1,2,0,1,1\n");
        assert!(
            e.contains("row 3") && e.contains("does not increase"),
            "{e}"
        );
        let e = err("time,x,y,voltage,current\n0,0,0,1,1\n1,0,0,1,1\n");
        assert!(e.contains("row 1") && e.contains("zero distance"), "{e}");
        let e = err("time,x,y,voltage,current\n0,0,0,1,1\n1,1,0,NaN,1\n");
        assert!(e.contains("row 2") && e.contains("voltage"), "{e}");
        let e = err("time,x,y,voltage,current\n0,0,0,1,1\n1,1,0,,1\n");
        assert!(e.contains("row 2") && e.contains("voltage"), "{e}");
    }

    #[test]
    fn parquet_logs_read_like_csv() {
        use polars::prelude::*;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("log.parquet");
        let mut df = df!(
            "t" => [0.0f64, 1.0, 2.0],
            "x" => [0.0f64, 0.5, 1.0],
            "y" => [0.0f64, 0.0, 0.0],
            "voltage" => [10.0f64, 10.0, 10.0],
            "current" => [2.0f64, 2.0, 2.0],
        )
        .unwrap();
        ParquetWriter::new(std::fs::File::create(&p).unwrap())
            .finish(&mut df)
            .unwrap();
        let cfg = TelemetryConfig {
            columns: TelemetryColumns {
                time: "t".into(),
                ..Default::default()
            },
            ..Default::default()
        };
        let (segs, _) = Telemetry::read(&p, &cfg).unwrap().segments().unwrap();
        // 20 W at 0.5 m/s: 40 J/m.
        assert_eq!(segs.len(), 2);
        assert!(segs.iter().all(|s| (s.e_j_per_m() - 40.0).abs() < 1e-9));
    }

    #[test]
    fn a_jump_across_the_world_is_an_error_not_a_hang() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "j.csv",
            "time,x,y,voltage,current\n0,0,0,10,1\n1,1e12,0,10,1\n",
        );
        let cfg = TelemetryConfig::default();
        let e = Telemetry::read(&p, &cfg)
            .unwrap()
            .to_measurements(64, 64)
            .unwrap_err();
        assert!(
            e.to_string().contains("row 1") && e.to_string().contains("units"),
            "{e}"
        );
    }

    #[test]
    fn a_short_drive_over_a_huge_orthophoto_needs_memory_for_its_pixels_only() {
        // Two dense planes of 200,000 x 200,000 px would be a 640 GB allocation.
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "far.csv",
            "time,x,y,voltage,current\n0,10000,15000,10,2\n1,10000.5,15000,10,2\n2,10001,15000,10,2\n",
        );
        let cfg = TelemetryConfig::default();
        let (m, report) = Telemetry::read(&p, &cfg)
            .unwrap()
            .to_measurements(200_000, 200_000)
            .unwrap();
        assert_eq!((m.width(), m.height()), (200_000, 200_000));
        assert_eq!(report.measured_pixels, m.len());
        // 1 m at 0.1 m/px crosses 10 pixels of one row, each at 20 W over 0.5 m/s.
        let x0 = (10_000.0 / cfg.gsd_m) as usize;
        let y0 = (15_000.0 / cfg.gsd_m) as usize;
        assert_eq!(m.len(), 10, "{:?}", m.points());
        for (k, q) in m.points().iter().enumerate() {
            assert_eq!((q.x, q.y), (x0 + k, y0));
            assert!((q.e - 40.0).abs() < 1e-3, "{q:?}");
        }
    }

    #[test]
    fn time_units_convert_and_implausible_rates_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        // 5 Hz logged in nanoseconds.
        let p = write(
            dir.path(),
            "ns.csv",
            "time,x,y,voltage,current\n0,0,0,10,1\n200000000,0.1,0,10,1\n400000000,0.2,0,10,1\n",
        );
        let e = Telemetry::read(&p, &TelemetryConfig::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("ns.csv") && e.contains("time unit"), "{e}");
        let cfg = TelemetryConfig {
            time_unit: TimeUnit::Ns,
            ..Default::default()
        };
        let (segs, _) = Telemetry::read(&p, &cfg).unwrap().segments().unwrap();
        // 10 W over 0.2 s and 0.1 m: 20 J/m.
        assert!(segs.iter().all(|s| (s.e_j_per_m() - 20.0).abs() < 1e-9));
    }

    #[test]
    fn stationary_segments_can_be_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "s.csv",
            "time,x,y,voltage,current\n0,0,0,10,1\n1,0,0,10,1\n2,1,0,10,1\n",
        );
        let cfg = TelemetryConfig {
            skip_stationary: true,
            ..Default::default()
        };
        let (segs, stationary) = Telemetry::read(&p, &cfg).unwrap().segments().unwrap();
        assert_eq!((segs.len(), stationary), (1, 1));
        assert!((segs[0].e_j_per_m() - 10.0).abs() < 1e-9);
    }

    #[test]
    fn a_simulated_drive_ingests_back_to_the_map_it_drove_over() {
        use energymap_data::measure::LoggingConfig;
        use energymap_data::transect::{Orientation, Transect};
        let mut energy = Grid::filled(40, 10, 150.0f32);
        for x in 20..40 {
            *energy.get_mut(x, 4) = 230.0;
        }
        let drive = Transect {
            x: 2,
            y: 4,
            orientation: Orientation::Horizontal,
            length: 36,
        };
        let logging = LoggingConfig::default();
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
        let log = energymap_data::simulate_drive(&energy, &drive, 0.0, &logging, 5.0, &mut rng);
        assert_eq!(log.first().unwrap().time_s, 5.0);
        assert!(log.windows(2).all(|w| w[1].time_s > w[0].time_s));
        let config = TelemetryConfig::default();
        let t = Telemetry::from_samples(Path::new("sim"), log, &config).unwrap();
        let (m, report) = t.to_measurements(40, 10).unwrap();
        assert!((report.distance_m - 3.5).abs() < 1e-9, "{report:?}");
        for p in m.points() {
            assert_eq!(p.y, 4);
            // Away from the step, each pixel gets the e it has.
            if p.x < 18 {
                assert!((p.e - 150.0).abs() < 1e-3, "{p:?}");
            } else if p.x > 22 {
                assert!((p.e - 230.0).abs() < 1e-3, "{p:?}");
            }
        }
    }
}
