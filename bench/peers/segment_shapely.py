#!/usr/bin/env python3
"""The same labelling as `wayglass segment`, in Python with shapely 2.

Reads the PLY cloud that `wayglass cloud` writes and the GeoJSON that
`wayglass map export` writes, projects the map to the cloud's local
East-North-Up frame (the origin is in the PLY's `comment origin` line),
and labels every point as wayglass does: a ground plane (least squares
near the most common low height), intersections (inside the polygon),
streets (within half their width of the centre line), buildings (within
the tolerance of a footprint, the nearest winning, inside its height
range with the same slack), other. Vectorised the way shapely 2 is meant
to be used: STRtree bulk queries with predicates.

Prints one JSON object: points, index_ms (building the trees) and
label_ms (the labelling), medians over --repeat runs, and the counts.
Installs numpy, shapely and plyfile with pip if they are missing.
"""
import argparse
import json
import math
import subprocess
import sys
import time

try:
    import numpy as np
    import shapely
    from plyfile import PlyData
except ImportError:
    subprocess.check_call([sys.executable, "-m", "pip", "install", "-q", "numpy", "shapely>=2", "plyfile"])
    import numpy as np
    import shapely
    from plyfile import PlyData

A = 6378137.0
F = 1 / 298.257223563
E2 = F * (2 - F)


def ecef(lat, lon):
    lat, lon = np.radians(lat), np.radians(lon)
    n = A / np.sqrt(1 - E2 * np.sin(lat) ** 2)
    return np.stack([n * np.cos(lat) * np.cos(lon), n * np.cos(lat) * np.sin(lon), n * (1 - E2) * np.sin(lat)], -1)


def enu_fn(origin):
    lat0, lon0 = math.radians(origin[0]), math.radians(origin[1])
    o = ecef(np.array(origin[0]), np.array(origin[1]))
    east = np.array([-math.sin(lon0), math.cos(lon0), 0.0])
    north = np.array([-math.sin(lat0) * math.cos(lon0), -math.sin(lat0) * math.sin(lon0), math.cos(lat0)])

    def f(coords):
        c = np.asarray(coords, dtype=float)
        d = ecef(c[:, 1], c[:, 0]) - o
        return np.stack([d @ east, d @ north], -1)

    return f


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--geojson", required=True)
    ap.add_argument("--ply", required=True)
    ap.add_argument("--tolerance", type=float, default=1.5)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()

    ply = PlyData.read(a.ply)
    origin = None
    for c in ply.comments:
        w = c.split()
        if len(w) == 3 and w[0] == "origin":
            origin = (float(w[1]), float(w[2]))
    v = ply["vertex"]
    pts = np.stack([v["x"], v["y"], v["z"]], -1).astype(float)
    fc = json.load(open(a.geojson))
    origin = origin or tuple(fc["origin"])
    enu = enu_fn(origin)
    buildings, heights, isects, streets, widths = [], [], [], [], []
    for f in fc["features"]:
        p, g = f["properties"], f["geometry"]
        if p["kind"] == "building":
            polys = [g["coordinates"]] if g["type"] == "Polygon" else g["coordinates"]
            parts = [shapely.Polygon(enu(poly[0]), [enu(h) for h in poly[1:]]) for poly in polys]
            buildings.append(shapely.MultiPolygon(parts) if len(parts) > 1 else parts[0])
            heights.append((p["min_height_m"], p["height_m"]))
        elif p["kind"] == "intersection":
            isects.append(shapely.Polygon(enu(g["coordinates"][0])))
        elif p["kind"] == "street":
            c = enu(g["coordinates"])
            for i in range(len(c) - 1):
                streets.append(shapely.LineString(c[i:i + 2]))
                widths.append(p["width_m"])
    heights = np.array(heights)
    widths = np.array(widths)

    index_times, label_times = [], []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        btree = shapely.STRtree(buildings)
        itree = shapely.STRtree(isects)
        stree = shapely.STRtree(streets)
        t1 = time.perf_counter()
        labels = label(pts, btree, itree, stree, buildings, heights, widths, a.tolerance)
        t2 = time.perf_counter()
        index_times.append((t1 - t0) * 1e3)
        label_times.append((t2 - t1) * 1e3)
    counts = {name: int((labels == k).sum()) for k, name in enumerate(["other", "ground", "street", "intersection", "building"])}
    print(json.dumps({
        "points": len(pts),
        "index_ms": float(np.median(index_times)),
        "label_ms": float(np.median(label_times)),
        "runs": a.repeat,
        "counts": counts,
        "shapely": shapely.__version__,
    }))


def label(pts, btree, itree, stree, buildings, heights, widths, tol):
    n = len(pts)
    xy = shapely.points(pts[:, 0], pts[:, 1])
    z = pts[:, 2]
    # Ground: least-squares plane near the mode of the lower half.
    sample = pts[:: max(1, n // 60000)]
    zs = np.sort(sample[:, 2])
    lower = zs[: len(zs) // 2 + 1]
    hist, edges = np.histogram(lower, bins=np.arange(lower[0], lower[-1] + 0.2, 0.1))
    plane = np.array([0.0, 0.0, edges[np.argmax(hist)] + 0.05])
    for band in (0.5, 0.3):
        r = sample[:, 2] - (sample[:, :2] @ plane[:2] + plane[2])
        s = sample[np.abs(r) <= band]
        m = np.c_[s[:, 0], s[:, 1], np.ones(len(s))]
        plane = np.linalg.lstsq(m, s[:, 2], rcond=None)[0]
        plane[:2] = np.clip(plane[:2], -0.1, 0.1)
    r = s[:, 2] - (s[:, :2] @ plane[:2] + plane[2])
    gtol = float(np.clip(3 * 1.4826 * np.median(np.abs(r)), 0.15, 0.6))
    zrel = z - (pts[:, :2] @ plane[:2] + plane[2])
    ground = (zrel <= gtol) & (zrel >= -3 * gtol)
    labels = np.zeros(n, dtype=np.uint8)
    gi = np.nonzero(ground)[0]
    labels[gi] = 1
    # Streets, then intersections over them.
    pi, si = stree.query(xy[gi], predicate="dwithin", distance=float(widths.max()) / 2)
    d = shapely.distance(xy[gi][pi], np.asarray(stree.geometries)[si])
    on = d <= widths[si] / 2
    labels[gi[np.unique(pi[on])]] = 2
    pi, ii = itree.query(xy[gi], predicate="contains_properly") if False else itree.query(xy[gi], predicate="within")
    labels[gi[pi]] = 3
    # Buildings: the nearest footprint within the tolerance and its height.
    oi = np.nonzero(~ground)[0]
    pi, bi = btree.query(xy[oi], predicate="dwithin", distance=tol)
    d = shapely.distance(xy[oi][pi], np.asarray(buildings, dtype=object)[bi])
    zr = zrel[oi][pi]
    ok = (zr >= heights[bi, 0] - 2.0) & (zr <= heights[bi, 1] * 1.25 + 2.0)
    pi, bi, d = pi[ok], bi[ok], d[ok]
    order = np.lexsort((bi, d, pi))
    pi, bi = pi[order], bi[order]
    first = np.unique(pi, return_index=True)[1]
    labels[oi[pi[first]]] = 4
    return labels


if __name__ == "__main__":
    main()
