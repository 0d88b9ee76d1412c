#!/usr/bin/env python3
"""Frame latency of `wayglass stream` driven as a display pipeline drives it
(issue 24; not in CI).

Helsinki, the demo's route (railway station to Ateneum) with synthetic
panoramas from `pano synth-route --every 12`, N poses (default 240) walking
it at 1.4 m/s looking along it (a little sway of the head), one pose line
written and its frame read back from stdout before the next is written.
The latency of a frame is from the pose line's write to its last byte read.
The first `--warmup` frames (default 20) are dropped.

    bench/stream.py [--poses 240] [--display moverio-bt300] [--layers all]
                    [--background transparent] [--no-pano] [--runs 3]
                    [--in-flight 1] [--peer] [--all-panoramas] [--resident N]
                    [--hz 60 --walk-speed 1.4] [--stereo]

By default the walk covers the route in N frames, as fast as the stream
draws them: about 1.4 m a frame, some 50 times a walker's pace, so a
stream that prepares panoramas as it reaches them (the default; see
`--all-panoramas`) does so all through the run. `--hz 60 --walk-speed 14`
asks for 60 frames a second of a walk ten times a walker's pace.
The stream is asked to hand its frames to the pipe by reference
(`--zero-copy`), as a display pipeline that reads the pipe would; `--copy`
measures the stream's default (frames copied in), and must be given for a
binary older than that option.
`--in-flight 2` keeps two pose lines ahead of the frame being read, as a
display pipeline that renders one frame while it shows the one before.
`--peer` times, in the same run, OpenCV's projectPoints plus a numpy
z-buffer of the panorama's ~131 k-point cloud (step 4 of a 2816 x 1408
panorama, 100 m) into a 1280 x 720 label mask: a Python peer doing the
least a frame must do (needs opencv-python-headless and numpy).

Prints per run p50/p90/p99 (latency) and the slowest frame (ms; with the feed, the
frames at a panorama not seen before are among them: none waits for its
panorama), the first frame (the stream's start included), and the stream
process's peak resident memory (VmHWM); then the medians over the runs.
"""
import argparse, json, math, os, statistics, subprocess, sys, tempfile, threading, time

ap = argparse.ArgumentParser()
ap.add_argument("--poses", type=int, default=240)
ap.add_argument("--warmup", type=int, default=20)
ap.add_argument("--display", default="moverio-bt300")
ap.add_argument("--layers", default="all")
ap.add_argument("--background", default="transparent")
ap.add_argument("--no-pano", action="store_true", help="OSM only, no panoramas")
ap.add_argument("--runs", type=int, default=3)
ap.add_argument("--in-flight", type=int, default=1)
ap.add_argument("--adapter", default="gpu")
ap.add_argument("--peer", action="store_true")
ap.add_argument("--hz", type=float,
                help="pace the pose lines at this rate (a frame is asked for no sooner than 1/hz after the last), "
                     "the poses --walk-speed / hz apart, from the route's start: a walk in real time")
ap.add_argument("--walk-speed", type=float, default=1.4, help="with --hz, metres a second")
ap.add_argument("--all-panoramas", action="store_true",
                help="prepare every panorama before the first frame (else the stream's feed prepares them as the walk reaches them)")
ap.add_argument("--resident", type=int, help="the feed's --resident")
ap.add_argument("--profile", help="the stream's --profile file (of the last run), and its stderr beside it (.stderr)")
ap.add_argument("--profile-passes", action="store_true", help="with --profile, each pass's GPU time too")
ap.add_argument("--copy", action="store_true",
                help="without the stream's --zero-copy (frames copied into the pipe: the stream's default, and an older binary's only way)")
ap.add_argument("--stereo", action="store_true",
                help="both eyes (stream --stereo): a line's frame is the pair, left then right, and its latency until the right eye's last byte")
ap.add_argument("--bin", default="target/release/wayglass")
ap.add_argument("--keep", help="keep the route and panoramas in this folder")
a = ap.parse_args()
root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
os.chdir(root)
osm = "osm_samples/helsinki-center.osm.pbf"
tmp = a.keep or tempfile.mkdtemp(prefix="wayglass-stream-bench-")
os.makedirs(tmp, exist_ok=True)
route = os.path.join(tmp, "route.geojson")
panos = os.path.join(tmp, "panos")
if not os.path.exists(route):
    subprocess.run([a.bin, "route", "--osm", osm, "--from", "60.17100,24.94210", "--to", "Ateneum",
                    "--out", route], check=True, stderr=subprocess.DEVNULL)
if not a.no_pano and not os.path.exists(os.path.join(panos, "panos.json")):
    subprocess.run([a.bin, "pano", "synth-route", "--osm", osm, "--line", route, "--every", "12",
                    "--out", panos], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
line = json.load(open(route))["geometry"]["coordinates"]  # [lon, lat]

# The walk: arc length along the route, metres in a local tangent plane.
lat0 = line[0][1]
mx = 111_320 * math.cos(math.radians(lat0))
my = 111_320
pts = [((lon - line[0][0]) * mx, (lat - lat0) * my) for lon, lat in line]
seg = [math.dist(pts[i], pts[i + 1]) for i in range(len(pts) - 1)]
length = sum(seg)


def at(s):
    for i, l in enumerate(seg):
        if s <= l or i == len(seg) - 1:
            f = min(1.0, s / l) if l > 0 else 0.0
            x = pts[i][0] + f * (pts[i + 1][0] - pts[i][0])
            y = pts[i][1] + f * (pts[i + 1][1] - pts[i][1])
            bearing = math.degrees(math.atan2(pts[i + 1][0] - pts[i][0], pts[i + 1][1] - pts[i][1]))
            return x, y, bearing % 360
        s -= l


step_m = a.walk_speed / a.hz if a.hz else length / max(1, a.poses - 1)


def pose(i):
    s = min(length, i * step_m)
    x, y, b = at(s)
    sway = 12 * math.sin(i / 9)
    return json.dumps({"t": i * step_m / a.walk_speed,
                       "lat": lat0 + y / my, "lon": line[0][0] + x / mx,
                       "heading": (b + sway) % 360, "pitch": -3 + 2 * math.sin(i / 5),
                       "roll": 0.0, "accuracy_m": 3.0}) + "\n"


def size_of(display):
    if display.startswith("custom:"):
        w, h = display.split(":")[1].split(",")[:2]
        return int(w), int(h)
    return {"moverio-bt300": (1280, 720), "vuzix-m100": (428, 240), "phone": (1920, 1080)}[display]


w, h = size_of(a.display)
frame_bytes = w * h * 4 * (2 if a.stereo else 1)


def peak_mib(pid):
    with open(f"/proc/{pid}/status") as f:
        for l in f:
            if l.startswith("VmHWM:"):
                return int(l.split()[1]) / 1024
    return float("nan")


def run_once():
    cmd = [a.bin, "stream", "--osm", osm, "--route", route, "--display", a.display,
           "--layers", a.layers, "--background", a.background, "--adapter", a.adapter]
    if not a.no_pano:
        cmd += ["--pano", panos]
        if a.all_panoramas:
            cmd += ["--all-panoramas"]
        if a.resident:
            cmd += ["--resident", str(a.resident)]
    if not a.copy:
        cmd += ["--zero-copy"]
    if a.stereo:
        cmd += ["--stereo"]
    if a.profile:
        cmd += ["--profile", a.profile]
        if a.profile_passes:
            cmd += ["--profile-passes"]
    err = open(a.profile + ".stderr", "w") if a.profile else subprocess.DEVNULL
    p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, bufsize=0)
    # A frame in one write, as a display pipeline's shared buffer would
    # take it: the pipe made a frame big where the system lets it
    # (F_SETPIPE_SZ; past /proc/sys/fs/pipe-max-size only with
    # CAP_SYS_RESOURCE, else as big as that allows). On this project's
    # machine the size made no difference: a 1280 x 720 RGBA frame costs
    # some 3.3 ms through a pipe at 64 KiB and at 1 MiB alike.
    try:
        import fcntl
        try:
            fcntl.fcntl(p.stdout.fileno(), 1031, max(frame_bytes, 65536))
        except OSError:
            with open("/proc/sys/fs/pipe-max-size") as f:
                fcntl.fcntl(p.stdout.fileno(), 1031, int(f.read()))
    except (OSError, ValueError):
        pass
    buf = bytearray(frame_bytes)
    view = memoryview(buf)
    lines = [pose(i).encode() for i in range(a.poses)]
    sent = []
    lat = []
    got_at = []
    peak = 0.0
    written = 0
    for i in range(min(a.in_flight, a.poses)):
        sent.append(time.perf_counter())
        p.stdin.write(lines[i])
        written += 1
    for i in range(a.poses):
        got = 0
        while got < frame_bytes:
            n = p.stdout.readinto(view[got:])
            if not n:
                print(f"stream ended after {i} frames", file=sys.stderr)
                sys.exit(1)
            got += n
        got_at.append(time.perf_counter())
        lat.append((got_at[-1] - sent[i]) * 1e3)
        if written < a.poses:
            if a.hz:
                due = sent[-1] + 1.0 / a.hz
                while time.perf_counter() < due:
                    time.sleep(max(0.0, due - time.perf_counter()))
            sent.append(time.perf_counter())
            p.stdin.write(lines[written])
            written += 1
        if i % 20 == 0:
            peak = max(peak, peak_mib(p.pid))
    peak = max(peak, peak_mib(p.pid))
    p.stdin.close()
    p.wait()
    gaps = [(b - t) * 1e3 for t, b in zip(got_at, got_at[1:])]
    return lat, gaps, peak


def pct(v, q):
    v = sorted(v)
    return v[min(len(v) - 1, int(round(q * (len(v) - 1))))]


def peer():
    import numpy as np, cv2
    cloud = os.path.join(tmp, "peer_cloud.ply")
    pano = os.path.join(tmp, "peer_pano")
    if not os.path.exists(cloud):
        subprocess.run([a.bin, "pano", "synth", "--osm", osm, "--at", f"{line[3][1]},{line[3][0]}",
                        "--size", "2816x1408", "--out", pano], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        subprocess.run([a.bin, "cloud", "--pano", pano, "--step", "4", "--max-range", "100",
                        "--out", cloud], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    data = open(cloud, "rb").read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode().splitlines()
    n = next(int(l.split()[2]) for l in header if l.startswith("element vertex"))
    types = {"float": "<f4", "double": "<f8", "uchar": "u1", "ushort": "<u2", "uint": "<u4", "int": "<i4"}
    dt = np.dtype([(l.split()[2], types[l.split()[1]]) for l in header if l.startswith("property")])
    v = np.frombuffer(data, dtype=dt, count=n, offset=end)
    xyz = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    labels = (np.arange(n) % 250 + 1).astype(np.uint8)
    k = np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]])
    centre = xyz.mean(axis=0)
    times = []
    for i in range(60):
        yaw = math.radians(i * 3)
        # Camera looking along east-north at yaw, OpenCV axes (x right, y down, z forward).
        fwd = np.array([math.sin(yaw), math.cos(yaw), 0.0])
        right = np.array([math.cos(yaw), -math.sin(yaw), 0.0])
        down = np.array([0.0, 0.0, -1.0])
        r = np.stack([right, down, fwd])
        rvec, _ = cv2.Rodrigues(r)
        tvec = -r @ (centre + np.array([0, 0, 1.6]))
        t0 = time.perf_counter()
        cam = xyz @ r.T + tvec
        front = cam[:, 2] > 0.05
        px, _ = cv2.projectPoints(xyz[front], rvec, tvec, k, None)
        px = px.reshape(-1, 2)
        z = cam[front, 2]
        u = px[:, 0].astype(np.int32)
        vv = px[:, 1].astype(np.int32)
        ok = (u >= 0) & (u < 1280) & (vv >= 0) & (vv < 720)
        u, vv, z, lab = u[ok], vv[ok], z[ok], labels[front][ok]
        order = np.argsort(-z)  # far first, near overwrites
        mask = np.zeros((720, 1280), np.uint8)
        mask[vv[order], u[order]] = lab[order]
        times.append((time.perf_counter() - t0) * 1e3)
    return n, statistics.median(times[5:])


runs = []
for r in range(a.runs):
    lat, gaps, peak = run_once()
    kept = lat[a.warmup:]
    kept_gaps = gaps[a.warmup:]
    p50, p90, p99 = pct(kept, 0.5), pct(kept, 0.9), pct(kept, 0.99)
    g50, g99 = pct(kept_gaps, 0.5), pct(kept_gaps, 0.99)
    runs.append((p50, p90, p99, peak, g50, g99))
    print(f"run {r + 1}: p50 {p50:.1f} ms  p90 {p90:.1f} ms  p99 {p99:.1f} ms  max {max(kept):.1f} ms  "
          f"first {lat[0]:.0f} ms  interval p50 {g50:.1f} ms  p99 {g99:.1f} ms  peak RSS {peak:.0f} MiB", flush=True)
med = [statistics.median(x[i] for x in runs) for i in range(6)]
print(f"stream {a.display} layers={a.layers} background={a.background} "
      f"{'no panoramas' if a.no_pano else 'with panoramas'} in-flight={a.in_flight}, "
      f"{a.poses} poses, median of {a.runs} runs: p50 {med[0]:.1f} ms  p90 {med[1]:.1f} ms  "
      f"p99 {med[2]:.1f} ms  interval p50 {med[4]:.1f} ms  p99 {med[5]:.1f} ms  peak RSS {med[3]:.0f} MiB")
if a.peer:
    n, ms = peer()
    print(f"peer: OpenCV projectPoints + numpy z-buffer, {n} points into 1280 x 720: {ms:.1f} ms a frame; "
          f"stream p50 / peer = {med[0] / ms:.2f}")
