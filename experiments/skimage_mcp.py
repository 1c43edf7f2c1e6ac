"""Peer timing for the planner benchmark: scikit-image's MCP_Geometric.find_costs (Cython).

Same setting as `cargo bench --profile dev -p energymap-planner`: random maps with e uniform in
[100, 250] J/m, 8-connected, edge cost = step length x mean of the two pixels, single source at
the top-left corner. Prints one JSON object and writes it to target/criterion/skimage_mcp.json.
Also saves the 256x256 map as .npy with its corner cost, so the Rust planner can be checked on
exactly the same input:

    pip install scikit-image numpy
    python3 experiments/skimage_mcp.py
    cargo run -p energymap-cli -- plan --map target/criterion/mcp_256.npy --from 0,0 --to 255,255 --out /tmp/p.csv --json
"""

import json
import os
import time

import numpy as np
import skimage
from skimage.graph import MCP_Geometric

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
OUT = os.path.join(ROOT, "target", "criterion")


def best_of(n_runs, fn):
    times = []
    for _ in range(n_runs):
        t = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t)
    return min(times), result


def main():
    os.makedirs(OUT, exist_ok=True)
    rng = np.random.default_rng(0)
    report = {"skimage": skimage.__version__, "numpy": np.__version__, "sizes": []}
    for n in (256, 1024, 4096):
        costs = rng.uniform(100.0, 250.0, size=(n, n))
        runs = 5 if n < 4096 else 2

        def field():
            mcp = MCP_Geometric(costs, fully_connected=True)
            cumulative, _ = mcp.find_costs([(0, 0)])
            return cumulative

        seconds, cumulative = best_of(runs, field)
        report["sizes"].append(
            {"size": n, "find_costs_seconds": seconds, "corner_cost": float(cumulative[n - 1, n - 1])}
        )
        if n == 256:
            np.save(os.path.join(OUT, "mcp_256.npy"), costs.astype(np.float32))
            # The same map in float32, as the Rust planner reads it.
            mcp = MCP_Geometric(costs.astype(np.float32).astype(np.float64), fully_connected=True)
            c32, _ = mcp.find_costs([(0, 0)])
            report["corner_cost_256_float32_map"] = float(c32[n - 1, n - 1])
    text = json.dumps(report, indent=2)
    with open(os.path.join(OUT, "skimage_mcp.json"), "w") as f:
        f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
