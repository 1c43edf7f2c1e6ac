#!/usr/bin/env python3
"""scikit-learn peer of the energymap-gp-baseline crate.

  python3 experiments/gp_sklearn.py reference   # writes crates/gp-baseline/tests/data/sklearn_gp.json
  python3 experiments/gp_sklearn.py bench       # times sklearn, then the Rust criterion bench, same run
  python3 experiments/gp_sklearn.py peer N SIZE RUNS   # one JSON line: sklearn's time and error
                                                       # (what `cargo xtask bench` runs)

Needs `pip install scikit-learn numpy`. The test suite reads the committed JSON; only this script
needs Python. Both sides build the benchmark case from the same closed-form generator
(`bench_case` here, `bench_case` in crates/gp-baseline/benches/gp.rs).
"""
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import sklearn
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, WhiteKernel

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GSD = 0.1


def bench_case(n, size):
    """n pixels of a size x size map on the R2 low-discrepancy sequence, values from a
    piecewise-constant class map plus a smooth term and a deterministic pseudo-noise (J/m)."""
    g = 1.32471795724474602596
    a1, a2 = 1.0 / g, 1.0 / (g * g)
    pts, vals = [], []
    for i in range(n):
        px = math.floor(((0.5 + a1 * (i + 1)) % 1.0) * size)
        py = math.floor(((0.5 + a2 * (i + 1)) % 1.0) * size)
        cls = (px // 64 + py // 64) % 3
        base = (117.0, 185.0, 250.0)[cls]
        smooth = 10.0 * math.sin(px / 17.0) * math.cos(py / 23.0)
        h = math.sin(i * 12.9898) * 43758.5453
        noise = 3.0 * ((h - math.floor(h)) - 0.5)
        pts.append([(px + 0.5) * GSD, (py + 0.5) * GSD])
        vals.append(base + smooth + noise)
    return np.array(pts), np.array(vals)


def truth(size):
    """The case's true map (`bench_truth` in the gp-baseline crate), [row, col]."""
    py, px = np.mgrid[0:size, 0:size]
    base = np.array([117.0, 185.0, 250.0])[(px // 64 + py // 64) % 3]
    return base + 10.0 * np.sin(px / 17.0) * np.cos(py / 23.0)


def sk_kernel(kind, s2, ell, noise, fixed):
    b = "fixed" if fixed else (1e-5, 1e5)
    base = RBF(ell, "fixed" if fixed else (1e-5, 1e5)) if kind == "rbf" else Matern(
        ell, "fixed" if fixed else (1e-5, 1e5), nu=2.5)
    return ConstantKernel(s2, b) * base + WhiteKernel(noise, "fixed" if fixed else (1e-10, 1e5))


def reference():
    x, y = bench_case(60, 192)
    q = np.array([[0.05 + 0.47 * i, 19.1 - 0.41 * i] for i in range(40)])
    ymean = y.mean()
    cases = []
    for kind, s2, ell, noise in [("rbf", 2500.0, 2.5, 4.0), ("matern52", 2000.0, 3.5, 2.0)]:
        gp = GaussianProcessRegressor(sk_kernel(kind, s2, ell, noise, True), optimizer=None,
                                      normalize_y=False)
        gp.fit(x, y - ymean)
        mean, std = gp.predict(q, return_std=True)
        free = GaussianProcessRegressor(sk_kernel(kind, s2, ell, noise, False), optimizer=None,
                                        normalize_y=False).fit(x, y - ymean)
        lml, grad = free.log_marginal_likelihood(free.kernel_.theta, eval_gradient=True)
        opt = GaussianProcessRegressor(sk_kernel(kind, s2, ell, noise, False), normalize_y=False,
                                       n_restarts_optimizer=0).fit(x, y - ymean)
        cases.append({
            "kernel": kind, "signal_variance": s2, "length_scale": ell, "noise_variance": noise,
            "lml": gp.log_marginal_likelihood_value_,
            # d lml / d [ln s2, ln l, ln noise]
            "lml_gradient": grad.tolist(),
            # predictive mean (constant mean added back) and std including the white noise
            "mean": (mean + ymean).tolist(), "std": std.tolist(),
            "optimised_lml": opt.log_marginal_likelihood_value_,
            "optimised_theta": np.exp(opt.kernel_.theta).tolist(),
        })
    out = {"sklearn": sklearn.__version__, "points": x.tolist(), "values": y.tolist(),
           "queries": q.tolist(), "cases": cases}
    path = os.path.join(ROOT, "crates/gp-baseline/tests/data/sklearn_gp.json")
    with open(path + ".tmp", "w") as f:
        json.dump(out, f, indent=1)
    os.replace(path + ".tmp", path)
    print("wrote", path)


def timed_fit_predict(n, size, runs):
    """Best of `runs` fits (n_restarts_optimizer=1, as the crate's default of one restart) and
    mean + std predictions at every pixel; the fit's LML and the mean map's MARE."""
    x, y = bench_case(n, size)
    ym = y - y.mean()
    var, extent = ym.var(), np.ptp(x, axis=0).max()
    grid = np.array([[(c + 0.5) * GSD, (r + 0.5) * GSD] for r in range(size) for c in range(size)])

    def run():
        kernel = (ConstantKernel(var, (1e-3 * var, 1e2 * var))
                  * RBF(extent / 10.0, (1e-3 * extent, 10.0 * extent))
                  + WhiteKernel(0.01 * var, (1e-8 * var, var)))
        t0 = time.perf_counter()
        gp = GaussianProcessRegressor(kernel, normalize_y=False, n_restarts_optimizer=1,
                                      random_state=0).fit(x, ym)
        t1 = time.perf_counter()
        mean, std = gp.predict(grid, return_std=True)
        t2 = time.perf_counter()
        return t1 - t0, t2 - t1, gp.log_marginal_likelihood_value_, mean

    results = [run() for _ in range(runs)]
    fit_s = min(r[0] for r in results)
    pred_s = min(r[1] for r in results)
    t = truth(size).ravel()
    mare = float(np.mean(np.abs(results[0][3] + y.mean() - t) / t))
    return fit_s, pred_s, results[0][2], mare


def peer():
    n, size, runs = (int(v) for v in sys.argv[2:5])
    fit_s, pred_s, lml, mare = timed_fit_predict(n, size, runs)
    print(json.dumps({"sklearn": sklearn.__version__, "numpy": np.__version__, "n": n,
                      "size": size, "fit_s": fit_s, "predict_s": pred_s, "lml": lml,
                      "mare": mare}))


def bench():
    n, size = 1000, 256
    fit_s, pred_s, lml, _ = timed_fit_predict(n, size, 3)
    print(f"scikit-learn {sklearn.__version__}: fit {fit_s:.3f} s, predict (mean+std) {pred_s:.3f} s, "
          f"lml {lml:.3f}")
    subprocess.run(["cargo", "bench", "--profile", "dev", "-p", "energymap-gp-baseline", "--bench", "gp",
                    "--", "exact_n1000"], cwd=ROOT, check=True)
    est = os.path.join(ROOT, "target/criterion/gp/exact_n1000_fit_predict_256/new/estimates.json")
    with open(est) as f:
        rust_s = json.load(f)["mean"]["point_estimate"] / 1e9
    with open(os.path.join(ROOT, "target/criterion/gp_fit_n1000.json")) as f:
        ours = json.load(f)
    res = {"sklearn": sklearn.__version__, "n": n, "size": size,
           "sklearn_fit_s": fit_s, "sklearn_predict_s": pred_s,
           "sklearn_total_s": fit_s + pred_s, "sklearn_lml": lml,
           "energymap_total_s": rust_s, "energymap_fit_s": ours["fit_s"],
           "energymap_predict_s": ours["predict_s"], "energymap_lml": ours["lml"], "speedup": (fit_s + pred_s) / rust_s}
    out = os.path.join(ROOT, "target/criterion/gp_vs_sklearn.json")
    with open(out, "w") as f:
        json.dump(res, f, indent=1)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    {"reference": reference, "bench": bench, "peer": peer}[sys.argv[1] if len(sys.argv) > 1 else "reference"]()
