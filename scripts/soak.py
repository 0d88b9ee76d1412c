#!/usr/bin/env python3
"""Soak test (issue 23; not in CI): streams N frames (default 100,000)
through `wayglass stream` along the demo route, with synthetic panoramas
along it and random valid poses, and samples the stream process's resident
memory. Memory must stay flat: the last sample within 5% of the first
sample taken after the warm-up (the first 2% of the frames).

    scripts/soak.py [--frames 100000] [--display custom:160,90,450,450,80,45]

Prints one line per sample (frames, seconds, RSS MiB) and the verdict;
exits 1 if memory grew past 5%.
"""
import argparse, json, math, os, random, subprocess, sys, tempfile, threading, time

ap = argparse.ArgumentParser()
ap.add_argument("--frames", type=int, default=100_000)
ap.add_argument("--display", default="custom:160,90,450,450,80,45")
ap.add_argument("--bin", default="target/release/wayglass")
ap.add_argument("--samples", type=int, default=50)
ap.add_argument("--seed", type=int, default=23)
a = ap.parse_args()
root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
os.chdir(root)
osm = "osm_samples/helsinki-center.osm.pbf"
tmp = tempfile.mkdtemp(prefix="wayglass-soak-")
route = os.path.join(tmp, "route.geojson")
subprocess.run([a.bin, "route", "--osm", osm, "--from", "60.17100,24.94210", "--to", "Ateneum", "--out", route],
               check=True, stderr=subprocess.DEVNULL)
line = json.load(open(route))["geometry"]["coordinates"]
panos = os.path.join(tmp, "panos")
subprocess.run([a.bin, "pano", "synth-route", "--osm", osm, "--line", route, "--every", "12",
                "--size", "512x256", "--depth-size", "256x128", "--out", panos],
               check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
w, h = (int(v) for v in a.display.split(":")[1].split(",")[:2])
frame_bytes = w * h * 4
rng = random.Random(a.seed)

def pose(i):
    # A random point on the route, up to 8 m off it, any heading, a little
    # pitch and roll; accuracy claimed 1-10 m.
    k = rng.randrange(len(line) - 1)
    t = rng.random()
    lon = line[k][0] + t * (line[k + 1][0] - line[k][0])
    lat = line[k][1] + t * (line[k + 1][1] - line[k][1])
    lat += rng.uniform(-8, 8) / 111_320
    lon += rng.uniform(-8, 8) / (111_320 * math.cos(math.radians(lat)))
    return json.dumps({"t": i * 0.05, "lat": lat, "lon": lon, "heading": rng.uniform(0, 360),
                       "pitch": rng.uniform(-15, 10), "roll": rng.uniform(-5, 5),
                       "accuracy_m": rng.uniform(1, 10)}) + "\n"

p = subprocess.Popen([a.bin, "stream", "--osm", osm, "--route", route, "--pano", panos,
                      "--display", a.display, "--adapter", "cpu"],
                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)

def feed():
    for i in range(a.frames):
        p.stdin.write(pose(i).encode())
    p.stdin.close()

threading.Thread(target=feed, daemon=True).start()

def rss_mib():
    with open(f"/proc/{p.pid}/status") as f:
        for l in f:
            if l.startswith("VmRSS:"):
                return int(l.split()[1]) / 1024
    return float("nan")

every = max(1, a.frames // a.samples)
warm = max(1, a.frames // 50)
start = time.time()
samples = []
got = 0
while got < a.frames:
    chunk = p.stdout.read(frame_bytes)
    if len(chunk) < frame_bytes:
        print(f"stream ended after {got} frames", file=sys.stderr)
        sys.exit(1)
    got += 1
    if got % every == 0 or got == warm:
        r = rss_mib()
        samples.append((got, r))
        print(f"{got:7d} frames  {time.time() - start:8.1f} s  RSS {r:8.1f} MiB", flush=True)
p.wait()
after = [r for n, r in samples if n >= warm]
first, last, peak = after[0], after[-1], max(after)
growth = (last - first) / first
print(f"frames {got}, {got / (time.time() - start):.1f} fps; RSS after warm-up {first:.1f} MiB, "
      f"last {last:.1f} MiB ({100 * growth:+.2f}%), peak {peak:.1f} MiB")
sys.exit(0 if growth <= 0.05 else 1)
