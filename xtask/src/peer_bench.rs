//! The planner and the GP beside their peers, for `cargo xtask bench`, each pair in one run:
//! `energymap plan` end to end against scikit-image's MCP doing the same work
//! (`experiments/planner_skimage.py`), and the GP's fit and prediction against scikit-learn's
//! on the same measurements (`experiments/gp_sklearn.py peer`), both scored against the truth.
//! The peers run in a virtual environment under the target folder, made on first need.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use energymap_geo::{Crs, GeoTransform, Georef, map_file};
use energymap_gp_baseline::{
    ExactGp, FitOptions, GridSpec, Posterior, bench_case, bench_truth, fit_hyperparameters,
};
use energymap_grid::Grid;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// `energymap plan` and scikit-image on one map of each size, timed end to end.
#[derive(Debug, Serialize)]
pub struct PlannerRow {
    pub size: usize,
    /// Best wall time of the whole `energymap plan` process (s).
    pub energymap_s: f64,
    /// Best time of the peer script's work, imports and interpreter start left out (s).
    pub skimage_s: f64,
    /// The peer's time by phase in its best run (s).
    pub skimage_phases: Value,
    /// Both tools' energy-optimal path energy (J): equal when both found an optimum.
    pub energy_j: (f64, f64),
    /// Both tools' shortest-path length (m).
    pub shortest_length_m: (f64, f64),
}

/// The exact GP and scikit-learn on the same measurements, fit and predict (mean and sd at
/// every pixel), each scored by its mean map's error against the truth.
#[derive(Debug, Serialize)]
pub struct GpRow {
    pub n: usize,
    pub size: usize,
    pub energymap_fit_s: f64,
    pub energymap_predict_s: f64,
    pub energymap_mare: f64,
    pub energymap_lml: f64,
    pub sklearn_fit_s: f64,
    pub sklearn_predict_s: f64,
    pub sklearn_mare: f64,
    pub sklearn_lml: f64,
    pub sklearn: String,
}

/// Runs the planner pair at each of `sizes` (px), the best of `runs` each.
pub fn planner(root: &Path, sizes: &[usize], runs: usize) -> Result<Vec<PlannerRow>> {
    let python = peer_python(root)?;
    let bin = crate::process::energymap_binary(root)?;
    let work = root.join("target/peer-bench");
    std::fs::create_dir_all(work.join("ours"))?;
    std::fs::create_dir_all(work.join("skimage"))?;
    let mut rows = Vec::new();
    for &size in sizes {
        let map = work.join(format!("map_{size}.tif"));
        eprintln!("planner, {size} px: writing the map");
        write_map(&map, size)?;
        let (from, to) = ("0,0".to_string(), format!("{0},{0}", size - 1));
        eprintln!("planner, {size} px: scikit-image");
        let peer: Value = run_json(
            Command::new(&python)
                .arg(root.join("experiments/planner_skimage.py"))
                .arg(&map)
                .args([&from, &to])
                .arg(work.join("skimage"))
                .arg(runs.to_string()),
        )?;
        eprintln!("planner, {size} px: energymap plan");
        let mut best = f64::INFINITY;
        let mut ours = Value::Null;
        for _ in 0..runs {
            let t = Instant::now();
            ours = run_json(
                Command::new(&bin)
                    .args(["plan", "--pixels", "--json", "--from", &from, "--to", &to])
                    .arg("--map")
                    .arg(&map)
                    .arg("--out")
                    .arg(work.join("ours/path.csv")),
            )?;
            best = best.min(t.elapsed().as_secs_f64());
        }
        let num = |v: &Value, k: &str| v[k].as_f64().with_context(|| format!("no {k} in {v}"));
        rows.push(PlannerRow {
            size,
            energymap_s: best,
            skimage_s: num(&peer, "seconds")?,
            skimage_phases: peer["phases"].clone(),
            energy_j: (num(&ours, "energy_j")?, num(&peer, "energy_j")?),
            shortest_length_m: (
                num(&ours, "shortest_length_m")?,
                num(&peer, "shortest_length_m")?,
            ),
        });
    }
    Ok(rows)
}

/// Runs the GP pair: `n` measurements on a `size`-square map, the best of `runs` each.
pub fn gp(root: &Path, n: usize, size: usize, runs: usize) -> Result<GpRow> {
    const GSD: f64 = 0.1;
    let python = peer_python(root)?;
    eprintln!("GP, n = {n} on {size} px: scikit-learn");
    let peer: SklearnGp = serde_json::from_value(run_json(
        Command::new(&python)
            .arg(root.join("experiments/gp_sklearn.py"))
            .args(["peer", &n.to_string(), &size.to_string(), &runs.to_string()]),
    )?)?;
    eprintln!("GP, n = {n} on {size} px: energymap");
    let obs = bench_case(n, size, GSD)?;
    let grid = GridSpec::new(size, size, GSD)?;
    let (mut fit_s, mut predict_s) = (f64::INFINITY, f64::INFINITY);
    let (mut mare, mut lml) = (0.0, 0.0);
    for _ in 0..runs {
        let t = Instant::now();
        let report = fit_hyperparameters(&obs, &FitOptions::default())?;
        let gp = ExactGp::fit(&obs, &report.params)?;
        let fitted = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let map = gp.predict_grid(grid, true);
        predict_s = predict_s.min(t.elapsed().as_secs_f64());
        fit_s = fit_s.min(fitted);
        mare = mean_relative_error(&map.mean, size);
        lml = report.log_marginal_likelihood;
    }
    Ok(GpRow {
        n,
        size,
        energymap_fit_s: fit_s,
        energymap_predict_s: predict_s,
        energymap_mare: mare,
        energymap_lml: lml,
        sklearn_fit_s: peer.fit_s,
        sklearn_predict_s: peer.predict_s,
        sklearn_mare: peer.mare,
        sklearn_lml: peer.lml,
        sklearn: peer.sklearn,
    })
}

/// The planner rows and the GP row as docs/performance.md shows them.
pub fn markdown(planner: &[PlannerRow], gp: Option<&GpRow>) -> String {
    let mut s = String::new();
    if !planner.is_empty() {
        s.push_str(
            "Planner end to end: read the GeoTIFF map, the energy-optimal and the shortest \
             path corner to corner, waypoints, path CSV, waypoints CSV, GeoJSON and PNG. \
             `energymap plan` (its default, bidirectional search) timed as a whole process, \
             scikit-image's MCP script from its first read to its last write (imports left \
             out); best of each. Both find the same optimal energy. The shortest paths differ \
             by design: scikit-image lets a diagonal cut the corner of a blocked pixel, \
             energymap does not.\n\n\
             | map | energymap plan | scikit-image MCP | ratio | path energy, energymap / scikit-image | shortest path, energymap / scikit-image |\n\
             |---|---|---|---|---|---|\n",
        );
        for r in planner {
            s.push_str(&format!(
                "| {0} x {0} px | {1:.2} s | {2:.2} s | **{3:.2}x** | {4:.1} / {5:.1} J | {6:.2} / {7:.2} m |\n",
                r.size,
                r.energymap_s,
                r.skimage_s,
                r.skimage_s / r.energymap_s,
                r.energy_j.0,
                r.energy_j.1,
                r.shortest_length_m.0,
                r.shortest_length_m.1
            ));
        }
        s.push('\n');
    }
    if let Some(g) = gp {
        s.push_str(&format!(
            "GP: hyperparameters fitted (L-BFGS, one restart), then mean and sd at every pixel, \
             n = {} measurements on {size} x {size} px; scikit-learn {}. Error: mean absolute \
             relative error of the mean map against the truth.\n\n\
             | | fit | predict | total | MARE | log marginal likelihood |\n\
             |---|---|---|---|---|---|\n\
             | energymap | {:.2} s | {:.2} s | {:.2} s | {:.2} % | {:.1} |\n\
             | scikit-learn | {:.2} s | {:.2} s | {:.2} s | {:.2} % | {:.1} |\n\
             | ratio | {:.2}x | {:.2}x | **{:.2}x** | | |\n",
            g.n,
            g.sklearn,
            g.energymap_fit_s,
            g.energymap_predict_s,
            g.energymap_fit_s + g.energymap_predict_s,
            100.0 * g.energymap_mare,
            g.energymap_lml,
            g.sklearn_fit_s,
            g.sklearn_predict_s,
            g.sklearn_fit_s + g.sklearn_predict_s,
            100.0 * g.sklearn_mare,
            g.sklearn_lml,
            g.sklearn_fit_s / g.energymap_fit_s,
            g.sklearn_predict_s / g.energymap_predict_s,
            (g.sklearn_fit_s + g.sklearn_predict_s) / (g.energymap_fit_s + g.energymap_predict_s),
            size = g.size,
        ));
    }
    s
}

/// What `gp_sklearn.py peer` prints.
#[derive(Deserialize)]
struct SklearnGp {
    sklearn: String,
    fit_s: f64,
    predict_s: f64,
    lml: f64,
    mare: f64,
}

/// A `size`-square placed map: e uniform in 100-250 J/m (the planner bench's) with
/// untraversable discs, so the shortest path has to go round them.
fn write_map(path: &Path, size: usize) -> Result<()> {
    let mut rng = ChaCha8Rng::seed_from_u64(size as u64);
    let mut grid = Grid::from_fn(size, size, |_, _| rng.random_range(100.0f32..250.0));
    let radius = (size / 40).max(2) as i64;
    for _ in 0..(size / 256).max(2) {
        let (cx, cy) = (
            rng.random_range(size / 8..size - size / 8) as i64,
            rng.random_range(size / 8..size - size / 8) as i64,
        );
        for y in (cy - radius).max(0)..(cy + radius).min(size as i64) {
            for x in (cx - radius).max(0)..(cx + radius).min(size as i64) {
                if (x - cx).pow(2) + (y - cy).pow(2) <= radius * radius {
                    *grid.get_mut(x as usize, y as usize) = f32::NAN;
                }
            }
        }
    }
    let georef = Georef::from_transform(
        GeoTransform::north_up(500_000.0, 2_800_000.0, 0.1),
        Crs::epsg(32640)?,
    );
    map_file::write_energy_map(path, &grid, Some(&georef))?;
    Ok(())
}

fn mean_relative_error(mean: &Grid<f32>, size: usize) -> f64 {
    let mut sum = 0.0;
    for y in 0..size {
        for x in 0..size {
            let t = bench_truth(x, y);
            sum += (f64::from(*mean.get(x, y)) - t).abs() / t;
        }
    }
    sum / (size * size) as f64
}

/// A command's stdout's last line, as JSON; its stderr passes through.
fn run_json(cmd: &mut Command) -> Result<Value> {
    let out = cmd
        .stderr(std::process::Stdio::inherit())
        .output()
        .with_context(|| format!("running {:?}", cmd.get_program()))?;
    if !out.status.success() {
        bail!("{:?} failed ({})", cmd.get_program(), out.status);
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("");
    serde_json::from_str(line).with_context(|| format!("{:?} printed no JSON", cmd.get_program()))
}

/// A Python with scikit-image, scikit-learn, tifffile and Pillow: a virtual environment under
/// the target folder, made and filled from PyPI on first need.
fn peer_python(root: &Path) -> Result<PathBuf> {
    const PACKAGES: [&str; 5] = [
        "numpy",
        "scikit-image",
        "scikit-learn",
        "tifffile",
        "pillow",
    ];
    let target = crate::process::target_dir(root);
    let venv = target.join("peers-venv");
    let python = venv.join("bin").join("python");
    let ready = || {
        Command::new(&python)
            .args(["-c", "import skimage, sklearn, tifffile, PIL"])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !ready() {
        eprintln!(
            "the peers missing: installing {PACKAGES:?} into {}",
            venv.display()
        );
        crate::process::status(Command::new("python3").arg("-m").arg("venv").arg(&venv))?;
        crate::process::status(
            Command::new(&python)
                .args(["-m", "pip", "install", "--quiet"])
                .args(PACKAGES),
        )?;
        if !ready() {
            bail!(
                "installed the peers into {}, but they do not import",
                venv.display()
            );
        }
    }
    Ok(python)
}

#[cfg(test)]
mod tests {
    use super::*;
    use energymap_geo::MemoryCap;
    use energymap_planner::{Algorithm, BlockedPolicy, CostMap};

    #[test]
    fn the_bench_map_is_placed_walled_and_crossable_corner_to_corner() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.tif");
        write_map(&path, 256).unwrap();
        let placed = map_file::read_energy_map(&path, MemoryCap::default()).unwrap();
        assert_eq!(placed.georef.unwrap().crs.epsg, Some(32640));
        let blocked = placed.map.as_slice().iter().filter(|v| v.is_nan()).count();
        assert!(blocked > 0, "the map has walls");
        let map = energymap_grid::EnergyMap::new(placed.map, 0.1).unwrap();
        let map = CostMap::from_energy_map(&map, BlockedPolicy::Blocked).unwrap();
        let path = map
            .energy_path((0, 0), (255, 255), Algorithm::AStar)
            .unwrap();
        assert!(path.stats.energy_j > 0.0);
    }
}
