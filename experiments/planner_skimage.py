#!/usr/bin/env python3
"""The planner's peer end to end, for `cargo xtask bench`: what `energymap plan` does, done
with scikit-image the way a user would.

    planner_skimage.py MAP.tif X0,Y0 X1,Y1 OUT_DIR RUNS

Reads the single-band float GeoTIFF (NaN untraversable) with tifffile, finds the
energy-optimal path (MCP_Geometric over e: step length x mean of the two pixels, 8-connected,
the planner's edge cost) and the shortest path (the same over 1 on traversable ground), the
waypoints (Douglas-Peucker, skimage.measure.approximate_polygon, at the planner's default 0.5 m),
and writes what `plan` writes: the path CSV with e and cumulative energy, the waypoints CSV, a
GeoJSON of both paths and the waypoints in map coordinates, and a PNG of both paths over the
map in viridis. Times the whole of that (after the imports) RUNS times and prints one JSON
object: the best time, each phase's time in that run, and both paths' energy and length so the
caller can check that both tools found the same paths.
"""

import json
import math
import os
import sys
import time

import numpy as np
import skimage
import tifffile
from PIL import Image
from skimage.graph import MCP_Geometric
from skimage.measure import approximate_polygon

# matplotlib's viridis at 9 stops, interpolated to a 256-entry table (as the planner's
# picture uses viridis).
VIRIDIS = np.array([
    [68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
    [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]], dtype=np.float64)
LUT = np.stack([np.interp(np.linspace(0, 8, 256), np.arange(9), VIRIDIS[:, c])
                for c in range(3)], axis=1).astype(np.uint8)


def read(path):
    with tifffile.TiffFile(path) as tif:
        page = tif.pages[0]
        e = page.asarray().astype(np.float64)
        scale = page.tags["ModelPixelScaleTag"].value
        tie = page.tags["ModelTiepointTag"].value
    # corner-based: map x = x0 + col * sx, map y = y0 - row * sy
    return e, (tie[3], scale[0], tie[4], scale[1])


def energy_profile(e, cells, gsd):
    """e at each cell and the energy driven to it: step length x mean e of the two pixels."""
    rc = np.asarray(cells)
    vals = e[rc[:, 0], rc[:, 1]]
    steps = np.hypot(*np.diff(rc, axis=0).T) * gsd
    cumulative = np.concatenate([[0.0], np.cumsum(steps * 0.5 * (vals[1:] + vals[:-1]))])
    return vals, cumulative, float(steps.sum())


def path_of(costs, start, goal):
    mcp = MCP_Geometric(costs, fully_connected=True)
    mcp.find_costs([start], [goal])
    return mcp.traceback(goal)


def plan(map_path, start, goal, out_dir):
    t = [time.perf_counter()]
    e, (x0, sx, y0, sy) = read(map_path)
    gsd = sx
    t.append(time.perf_counter())
    traversable = np.isfinite(e)
    energy_costs = np.where(traversable, e, np.inf)
    planned = path_of(energy_costs, start, goal)
    t.append(time.perf_counter())
    shortest = path_of(np.where(traversable, 1.0, np.inf), start, goal)
    t.append(time.perf_counter())
    vals, cumulative, length = energy_profile(e, planned, gsd)
    _, s_cum, s_length = energy_profile(e, shortest, gsd)
    waypoints = approximate_polygon(np.asarray(planned, dtype=np.float64), 0.5 / gsd)
    t.append(time.perf_counter())

    def centres(cells):
        rc = np.asarray(cells, dtype=np.float64)
        return np.stack([x0 + (rc[:, 1] + 0.5) * sx, y0 - (rc[:, 0] + 0.5) * sy], axis=1)

    pc, sc, wc = centres(planned), centres(shortest), centres(waypoints)
    with open(os.path.join(out_dir, "path.csv"), "w") as f:
        f.write("x_px,y_px,x_m,y_m,x_map,y_map,e_j_per_m,cumulative_j\n")
        for (r, c), (mx, my), v, cu in zip(planned, pc, vals, cumulative):
            f.write(f"{c},{r},{(c + 0.5) * gsd},{(r + 0.5) * gsd},{mx:.3f},{my:.3f},{v},{cu}\n")
    with open(os.path.join(out_dir, "path.waypoints.csv"), "w") as f:
        f.write("index,x_px,y_px,x_m,y_m,x_map,y_map\n")
        for i, ((r, c), (mx, my)) in enumerate(zip(waypoints.astype(int), wc)):
            f.write(f"{i},{c},{r},{(c + 0.5) * gsd},{(r + 0.5) * gsd},{mx:.3f},{my:.3f}\n")
    line = lambda name, xy, props: {  # noqa: E731
        "type": "Feature", "properties": {"name": name, **props},
        "geometry": {"type": "LineString", "coordinates": xy.tolist()}}
    features = [line("energy-optimal", pc, {"length_m": length, "energy_j": cumulative[-1]}),
                line("shortest", sc, {"length_m": s_length, "energy_j": s_cum[-1]}),
                line("waypoints", wc, {"tolerance_m": 0.5})]
    with open(os.path.join(out_dir, "path.geojson"), "w") as f:
        json.dump({"type": "FeatureCollection", "features": features}, f, indent=1)
    t.append(time.perf_counter())
    lo, hi = np.nanmin(e), np.nanmax(e)
    index = np.clip((np.nan_to_num(e, nan=lo) - lo) / max(hi - lo, 1e-9) * 255, 0, 255)
    img = LUT[index.astype(np.uint8)]
    img[~traversable] = 40
    radius = max(e.shape) // 400
    for cells, colour in ((shortest, (255, 255, 255)), (planned, (230, 30, 30))):
        for r, c in cells:
            img[max(r - radius, 0):r + radius + 1, max(c - radius, 0):c + radius + 1] = colour
    Image.fromarray(img).save(os.path.join(out_dir, "path.png"))
    t.append(time.perf_counter())
    phases = dict(zip(["read", "energy_path", "shortest_path", "profiles_and_waypoints",
                       "csv_and_geojson", "png"], np.diff(t).tolist()))
    return t[-1] - t[0], phases, {
        "energy_j": float(cumulative[-1]), "length_m": length,
        "shortest_energy_j": float(s_cum[-1]), "shortest_length_m": s_length}


def main():
    map_path, a, b, out_dir, runs = sys.argv[1:6]
    # --from x,y (column, row) as `energymap plan --pixels` takes it; scikit-image takes (row, col).
    (xa, ya), (xb, yb) = (tuple(int(v) for v in p.split(",")) for p in (a, b))
    best = None
    for _ in range(int(runs)):
        result = plan(map_path, (ya, xa), (yb, xb), out_dir)
        if best is None or result[0] < best[0]:
            best = result
    seconds, phases, paths = best
    print(json.dumps({"skimage": skimage.__version__, "numpy": np.__version__,
                      "seconds": seconds, "phases": phases, **paths}))


if __name__ == "__main__":
    main()
