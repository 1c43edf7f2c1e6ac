//! `cargo xtask bench`: energymap beside the tools a user would compare it with, each pair in
//! one run on this machine. The U-Net's training and inference speed beside PyTorch's, on its
//! own encoder and on EfficientNet-Lite0: PyTorch runs first (`experiments/unet_torch.py` and
//! `experiments/efficientnet_torch.py bench`, the same architectures), installed from PyPI
//! into a virtual environment under the target folder when the machine's Python lacks it; then
//! burn. The planner end to end beside scikit-image, and the GP beside scikit-learn
//! ([`crate::peer_bench`]). Writes `experiments/results/bench.{md,json}` and the tables of
//! docs/performance.md.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use energymap_model::{Backbone, Throughput, UNetConfig, measure_throughput};
use serde::{Deserialize, Serialize};

#[derive(clap::Args)]
pub struct Args {
    /// Which pairs to run: unet (beside PyTorch), planner (beside scikit-image), gp (beside
    /// scikit-learn).
    #[arg(long, value_delimiter = ',', default_value = "unet,planner,gp")]
    suites: Vec<Suite>,
    /// Map sides (px) of the planner pair.
    #[arg(long, value_delimiter = ',', default_value = "4096,8192")]
    planner_sizes: Vec<usize>,
    /// Runs of each planner and GP measurement; the best counts.
    #[arg(long, default_value_t = 2)]
    runs: usize,
    /// U-Net widths (channels of the first level).
    #[arg(long, value_delimiter = ',', default_value = "16,32")]
    widths: Vec<usize>,
    /// Encoders: scratch, efficientnet-lite0 (its decoder widths follow --widths).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "scratch,efficientnet-lite0"
    )]
    encoders: Vec<Backbone>,
    /// Timed steps per measurement, after one warm-up.
    #[arg(long, default_value_t = 3)]
    steps: usize,
    /// Python with PyTorch; by default `python3`, or a virtual environment made for it.
    #[arg(long)]
    python: Option<PathBuf>,
    /// Leave docs/performance.md as it is.
    #[arg(long)]
    no_readme: bool,
}

#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
enum Suite {
    Unet,
    Planner,
    Gp,
}

/// Markers around the generated tables in docs/performance.md.
const BEGIN: &str = "<!-- speed table: cargo xtask bench -->";
const END: &str = "<!-- end of speed table -->";
const PEERS_BEGIN: &str = "<!-- peers table: cargo xtask bench -->";
const PEERS_END: &str = "<!-- end of peers table -->";
/// The GP pair's case: the reference's n = 1,000 measurements on a 256 px map.
const GP_CASE: (usize, usize) = (1000, 256);
const BATCH: usize = 4;
const SIZE: usize = 256;

pub fn run(args: &Args, root: &Path) -> Result<()> {
    if args.planner_sizes.iter().any(|&s| s < 16) || args.runs == 0 {
        bail!("--planner-sizes takes sides of at least 16 px, --runs at least 1");
    }
    let unet = if args.suites.contains(&Suite::Unet) {
        Some(unet(args, root)?)
    } else {
        None
    };
    let planner = if args.suites.contains(&Suite::Planner) {
        crate::peer_bench::planner(root, &args.planner_sizes, args.runs)?
    } else {
        Vec::new()
    };
    let gp = if args.suites.contains(&Suite::Gp) {
        Some(crate::peer_bench::gp(
            root, GP_CASE.0, GP_CASE.1, args.runs,
        )?)
    } else {
        None
    };
    let peers = crate::peer_bench::markdown(&planner, gp.as_ref());
    let machine = format!(
        "On {}, in one run of `cargo xtask bench`.\n\n",
        machine_line()
    );
    // Each suite's figures and table, as this run made them, and the commit they measured.
    let commit = energymap_study::results_page::commit(root);
    let mut suites = serde_json::Map::new();
    if let Some(r) = &unet {
        suites.insert(
            "unet".into(),
            serde_json::json!({ "markdown": r.markdown(), "commit": commit, "report": r }),
        );
    }
    if !peers.is_empty() {
        suites.insert(
            "peers".into(),
            serde_json::json!({
                "markdown": format!("{machine}{peers}"),
                "commit": commit,
                "planner": planner,
                "gp": gp,
            }),
        );
    }
    let dir = root.join("experiments/results");
    let text = write_results(&dir, suites)?;
    println!("{text}");
    if !args.no_readme {
        let doc = root.join("docs/performance.md");
        if let Some(r) = &unet {
            update_readme(&doc, &r.markdown())?;
        }
        if !peers.is_empty() {
            replace_between(&doc, PEERS_BEGIN, PEERS_END, &format!("{machine}{peers}"))?;
        }
        println!("docs/performance.md: the tables of this run replaced");
    }
    Ok(())
}

/// Writes `bench.json` and `bench.md` in `dir`: the suites of this run replace their earlier
/// figures there, and the suites it did not run keep theirs (each says the run it came from).
/// Returns the page.
fn write_results(dir: &Path, suites: serde_json::Map<String, serde_json::Value>) -> Result<String> {
    let path = dir.join("bench.json");
    let mut all: serde_json::Map<String, serde_json::Value> = fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    all.extend(suites);
    let mut text = String::new();
    for key in ["unet", "peers"] {
        if let Some(md) = all.get(key).and_then(|s| s["markdown"].as_str()) {
            text.push_str(md);
            text.push('\n');
        }
    }
    energymap_formats::io::write_text(&dir.join("bench.md"), &text)?;
    energymap_formats::io::write_text(&path, &serde_json::to_string_pretty(&all)?)?;
    Ok(text)
}

/// The U-Net pair: PyTorch, then burn, at each width and encoder.
fn unet(args: &Args, root: &Path) -> Result<Report> {
    if args.widths.is_empty() || args.widths.iter().any(|&w| w == 0 || w > 256) {
        bail!("--widths takes widths from 1 to 256");
    }
    let python = torch_python(args.python.as_deref(), root)?;
    let device = energymap_model::device("cpu")?;
    let mut rows = Vec::new();
    let mut torch_version = (String::new(), 0);
    for &encoder in &args.encoders {
        let torch = run_torch(&python, root, encoder, &args.widths)?;
        torch_version = (torch.torch.clone(), torch.threads);
        for &width in &args.widths {
            let config = UNetConfig {
                base_width: width,
                depth: encoder.default_depth(),
                encoder,
                ..UNetConfig::default()
            };
            eprintln!("burn, {} width {width}", encoder.name());
            let burn = measure_throughput(
                energymap_synthetic::generate,
                &config,
                BATCH,
                SIZE,
                args.steps,
                &device,
            )?;
            let peer = torch
                .rows
                .iter()
                .find(|r| r.width == width)
                .with_context(|| format!("PyTorch gave no row for width {width}"))?;
            rows.push(Row {
                encoder: encoder.name(),
                // The scratch U-Net's count; the pretrained encoder's is not tallied.
                forward_gflop: (encoder == Backbone::Scratch)
                    .then(|| config.forward_flop(SIZE) / 1e9),
                torch: peer.clone(),
                burn,
            });
        }
    }
    Ok(Report {
        torch_version: torch_version.0,
        threads: torch_version.1,
        machine: Machine::detect(),
        rows,
    })
}

#[derive(Serialize)]
struct Report {
    torch_version: String,
    threads: usize,
    machine: Machine,
    rows: Vec<Row>,
}

#[derive(Serialize)]
struct Row {
    encoder: &'static str,
    forward_gflop: Option<f64>,
    torch: TorchRow,
    burn: Throughput,
}

/// What `unet_torch.py` writes.
#[derive(Deserialize)]
struct TorchReport {
    torch: String,
    threads: usize,
    rows: Vec<TorchRow>,
}

#[derive(Clone, Serialize, Deserialize)]
struct TorchRow {
    width: usize,
    params: usize,
    train_images_per_s: f64,
    infer_images_per_s: f64,
}

/// The fp32 peak as cores x 2 FMA units x vector lanes x 2 flop x clock. Two FMA units per
/// core is an assumption (true of the server cores with AVX-512 this project runs on); the
/// clock is the highest the kernel reports now.
#[derive(Serialize)]
struct Machine {
    model: String,
    cores: usize,
    lanes: usize,
    ghz: f64,
    peak_gflops: f64,
}

impl Machine {
    fn detect() -> Self {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let lanes = if avx512() { 16 } else { 8 };
        let info = fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let field = |name: &str| {
            info.lines()
                .filter(|l| l.starts_with(name))
                .filter_map(|l| l.split(':').nth(1).map(|v| v.trim().to_owned()))
                .collect::<Vec<_>>()
        };
        let ghz = field("cpu MHz")
            .iter()
            .filter_map(|v| v.parse::<f64>().ok())
            .fold(0.0, f64::max)
            / 1e3;
        let model = field("model name").into_iter().next().unwrap_or_default();
        Self {
            model,
            cores,
            lanes,
            ghz,
            peak_gflops: (cores * 2 * lanes * 2) as f64 * ghz,
        }
    }
}

fn avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

impl Report {
    fn markdown(&self) -> String {
        let m = &self.machine;
        let mut s = format!(
            "{} ({} cores, {}-lane fp32 FMA, {:.2} GHz now: peak about {:.0} GFLOP/s), \
             256x256, batch 4; PyTorch {} with {} threads, then burn flex (patched), in one \
             run of `cargo xtask bench`. A training step is counted as 3x the forward pass.\n\n",
            m.model, m.cores, m.lanes, m.ghz, m.peak_gflops, self.torch_version, self.threads
        );
        s.push_str(
            "| encoder, width | PyTorch train / infer | burn train / infer | ratio train / infer | \
             GFLOP/s PyTorch | GFLOP/s burn | share of peak PyTorch / burn |\n\
             |---|---|---|---|---|---|---|\n",
        );
        for r in &self.rows {
            let (tt, ti) = (r.torch.train_images_per_s, r.torch.infer_images_per_s);
            let (bt, bi) = (r.burn.train_images_per_s, r.burn.infer_images_per_s);
            let (flop, gflops, shares) = match r.forward_gflop {
                Some(f) => {
                    let share = |g: f64| 100.0 * g / m.peak_gflops.max(1e-9);
                    let (gtt, gti, gbt, gbi) = (3.0 * f * tt, f * ti, 3.0 * f * bt, f * bi);
                    (
                        format!(", {f:.1} GFLOP forward"),
                        format!("{gtt:.0} / {gti:.0} | {gbt:.0} / {gbi:.0}"),
                        format!(
                            "{:.0} / {:.0} % train, {:.0} / {:.0} % infer",
                            share(gtt),
                            share(gbt),
                            share(gti),
                            share(gbi)
                        ),
                    )
                }
                None => (String::new(), "- | -".to_string(), "-".to_string()),
            };
            s.push_str(&format!(
                "| {} {} ({:.2} M params{flop}) | {tt:.2} / {ti:.2} images/s | \
                 {bt:.2} / {bi:.2} images/s | **{:.2}x / {:.2}x** | {gflops} | {shares} |\n",
                r.encoder,
                r.burn.width,
                r.burn.params as f64 / 1e6,
                bt / tt,
                bi / ti,
            ));
        }
        s
    }
}

/// A Python that imports torch: the one given, else `python3`, else a virtual environment
/// under the target folder with PyTorch installed from PyPI (CPU wheels first).
fn torch_python(given: Option<&Path>, root: &Path) -> Result<PathBuf> {
    if let Some(p) = given {
        if has_torch(p) {
            return Ok(p.to_path_buf());
        }
        bail!("{} cannot import torch", p.display());
    }
    let system = PathBuf::from("python3");
    if has_torch(&system) {
        return Ok(system);
    }
    let target = crate::process::target_dir(root);
    let venv = target.join("torch-venv");
    let python = venv.join("bin").join("python");
    if has_torch(&python) {
        return Ok(python);
    }
    eprintln!("PyTorch missing: installing it into {}", venv.display());
    crate::process::status(Command::new("python3").arg("-m").arg("venv").arg(&venv))?;
    let pip = |extra: &[&str]| {
        crate::process::status(
            Command::new(&python)
                .args(["-m", "pip", "install", "--quiet", "torch"])
                .args(extra),
        )
    };
    // PyTorch's own CPU index has the small CPU-only wheels; where it cannot be reached, fall
    // back at once (no retries) to PyPI's wheel, which also runs on the CPU.
    let cpu_index = [
        "--index-url",
        "https://download.pytorch.org/whl/cpu",
        "--retries",
        "0",
        "--timeout",
        "10",
    ];
    if pip(&cpu_index).is_err() {
        eprintln!("PyTorch's CPU index unreachable: installing torch from PyPI");
        pip(&[])?;
    }
    if !has_torch(&python) {
        bail!(
            "installed torch into {}, but it does not import",
            venv.display()
        );
    }
    Ok(python)
}

fn has_torch(python: &Path) -> bool {
    Command::new(python)
        .args(["-c", "import torch"])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn run_torch(
    python: &Path,
    root: &Path,
    encoder: Backbone,
    widths: &[usize],
) -> Result<TorchReport> {
    let out = std::env::temp_dir().join(format!("unet_torch-{}.json", std::process::id()));
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    eprintln!(
        "PyTorch ({}), {} widths {widths:?}",
        python.display(),
        encoder.name()
    );
    let mut command = Command::new(python);
    match encoder {
        Backbone::Scratch => command.arg(root.join("experiments/unet_torch.py")),
        Backbone::EfficientNetLite0 => {
            // The script imports numpy and Pillow at its top, which neither torch nor
            // efficientnet-lite-pytorch pulls in.
            ensure_module(python, "numpy", "numpy")?;
            ensure_module(python, "PIL", "Pillow")?;
            ensure_module(
                python,
                "efficientnet_lite_pytorch",
                "efficientnet-lite-pytorch",
            )?;
            command
                .arg(root.join("experiments/efficientnet_torch.py"))
                .arg("bench")
        }
    };
    crate::process::status(
        command
            .args(widths.iter().map(|w| w.to_string()))
            .env("THREADS", threads.to_string())
            .env("UNET_TORCH_OUT", &out)
            .env("LITE_TORCH_OUT", &out),
    )?;
    let text = fs::read_to_string(&out).with_context(|| format!("reading {}", out.display()))?;
    fs::remove_file(&out).ok();
    serde_json::from_str(&text).context("reading unet_torch.py's figures")
}

/// `module` importable by `python`, installed from PyPI as `package` where it is not.
fn ensure_module(python: &Path, module: &str, package: &str) -> Result<()> {
    let imports = Command::new(python)
        .args(["-c", &format!("import {module}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !imports {
        eprintln!("{module} missing: installing {package}");
        crate::process::status(
            Command::new(python).args(["-m", "pip", "install", "--quiet", package]),
        )?;
    }
    Ok(())
}

/// Replaces the text between the markers; fails, changing nothing, if they are missing.
fn update_readme(path: &Path, table: &str) -> Result<()> {
    replace_between(path, BEGIN, END, table)
}

/// Replaces what lies between the markers `begin` and `end` in the file at `path` (a generated
/// table) with `table`, atomically.
pub(crate) fn replace_between(path: &Path, begin: &str, end: &str, table: &str) -> Result<()> {
    let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let (Some(a), Some(b)) = (text.find(begin), text.find(end)) else {
        bail!("{} has no '{begin}' ... '{end}' markers", path.display());
    };
    if b < a {
        bail!("{}: the table's markers are out of order", path.display());
    }
    let updated = format!("{}{begin}\n{table}{}", &text[..a], &text[b..]);
    energymap_formats::io::write_text(path, &updated)?;
    Ok(())
}

/// The machine in one line: CPU model and cores.
pub(crate) fn machine_line() -> String {
    let m = Machine::detect();
    format!("{} ({} cores)", m.model, m.cores)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_of_some_suites_keeps_the_others_figures() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().to_path_buf();
        let suite = |md: &str| serde_json::json!({ "markdown": md });
        let mut first = serde_json::Map::new();
        first.insert("unet".into(), suite("| unet 1 |\n"));
        first.insert("peers".into(), suite("| peers 1 |\n"));
        write_results(&dir, first).unwrap();
        let mut second = serde_json::Map::new();
        second.insert("peers".into(), suite("| peers 2 |\n"));
        let text = write_results(&dir, second).unwrap();
        assert_eq!(text, "| unet 1 |\n\n| peers 2 |\n\n");
        assert_eq!(fs::read_to_string(dir.join("bench.md")).unwrap(), text);
        let json: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(dir.join("bench.json")).unwrap()).unwrap();
        assert_eq!(json["unet"]["markdown"], "| unet 1 |\n");
    }

    #[test]
    fn the_readme_table_is_replaced_between_its_markers_only() {
        let dir = tempfile_dir();
        let path = dir.join("README.md");
        fs::write(&path, format!("intro\n{BEGIN}\nold table\n{END}\nrest\n")).unwrap();
        update_readme(&path, "| new |\n").unwrap();
        let text = fs::read_to_string(&path).unwrap();
        assert_eq!(text, format!("intro\n{BEGIN}\n| new |\n{END}\nrest\n"));
        fs::write(&path, "no markers\n").unwrap();
        assert!(update_readme(&path, "| new |\n").is_err());
        assert_eq!(fs::read_to_string(&path).unwrap(), "no markers\n");
        fs::remove_dir_all(dir).ok();
    }

    fn tempfile_dir() -> PathBuf {
        let d = std::env::temp_dir().join(format!("xtask-bench-{}", std::process::id()));
        fs::create_dir_all(&d).unwrap();
        d
    }
}
