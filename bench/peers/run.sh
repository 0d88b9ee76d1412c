#!/usr/bin/env bash
# Segmentation against a Python + shapely 2 peer, in one run, on the same
# cloud: a 3328 x 1664 synthetic panorama on Aleksanterinkatu, one point
# per 6 x 6 pixels (the cloud benches/segment.rs labels). Prints both
# medians and their ratio.
set -euo pipefail
cd "$(dirname "$0")/../.."
tmp=$(mktemp -d)
cargo build --release -q
osm=osm_samples/helsinki-center.osm.pbf
./target/release/wayglass pano synth --osm $osm --at 60.16866,24.94550 --heading 80 --size 3328x1664 --out "$tmp/pano" 2>/dev/null
./target/release/wayglass cloud --pano "$tmp/pano" --step 6 --max-range 200 --out "$tmp/cloud.ply" 2>/dev/null
./target/release/wayglass map export --osm $osm --out "$tmp/map.geojson" 2>/dev/null
py=$(python3 bench/peers/segment_shapely.py --geojson "$tmp/map.geojson" --ply "$tmp/cloud.ply" --repeat 5)
echo "python+shapely: $py"
cargo bench -q --bench segment -- 'segment_small_cloud|segmenter_new' 2>/dev/null | grep -E "^segment|time:"
ours=$(python3 -c "import json;print(json.load(open('target/criterion/segment/segment_small_cloud/new/estimates.json'))['median']['point_estimate']/1e6)")
ours_new=$(python3 -c "import json;print(json.load(open('target/criterion/segment/segmenter_new_helsinki/new/estimates.json'))['median']['point_estimate']/1e6)")
python3 - "$py" "$ours" "$ours_new" <<'PY'
import json, sys
py = json.loads(sys.argv[1]); ours = float(sys.argv[2]); ours_new = float(sys.argv[3])
print(f"labelling: wayglass {ours:.2f} ms, python+shapely {py['label_ms']:.1f} ms: {py['label_ms'] / ours:.1f}x")
print(f"indexes:   wayglass {ours_new:.1f} ms, python+shapely {py['index_ms']:.1f} ms")
PY
rm -rf "$tmp"
