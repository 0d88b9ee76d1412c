#!/usr/bin/env bash
# Runs every fuzz target for its minutes (15 for the PBF, depth-string and
# PLY readers, 3 for the rest), two at a time, then minimises each corpus
# into fuzz/corpus/<target>/ and packs it into fuzz/corpus/<target>.tar.gz
# (fuzz/corpus.sh), the files git tracks. Needs the nightly toolchain and
# cargo-fuzz.
# Logs (executions, coverage) go to $LOGS (default /tmp/fuzzlogs).
set -uo pipefail
cd "$(dirname "$0")"
LOGS=${LOGS:-/tmp/fuzzlogs}
mkdir -p "$LOGS"
SCALE=${SCALE:-1}
./corpus.sh unpack
run() { # target seconds
  local t=$1 s=$(( $2 * SCALE ))
  mkdir -p "corpus/$t" "work/$t"
  cp seeds/"$t"/* corpus/"$t"/* "work/$t/" 2>/dev/null
  "$BIN/$t" "work/$t" \
    -max_total_time="$s" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 \
    > "$LOGS/$t.log" 2>&1
  echo "$t exit $?" >> "$LOGS/summary.txt"
}
cargo +nightly fuzz build -O -s none >"$LOGS/build.log" 2>&1 || { echo "build failed"; exit 1; }
# Run copies of the binaries, so that later edits and builds do not touch
# the runs in flight.
BIN=$(mktemp -d)
cp target/x86_64-unknown-linux-gnu/release/{pbf,osm,gsv_depth,depth_png,image,ply,poses_jsonl,poses_csv,poses_colmap,poses_nvm,model_transform,gpx,geojson_route,osrm,style,pano_json,registration,scene_file} "$BIN/"
( run pbf 900; run gsv_depth 900; run ply 900 ) &
( run osm 300; for t in depth_png image poses_jsonl poses_csv poses_colmap poses_nvm model_transform gpx geojson_route osrm style pano_json registration scene_file; do run "$t" 180; done ) &
wait
# Minimise: the union of what was found and the old corpus, into corpus/.
for t in $(ls work); do
  rm -rf "min/$t" && mkdir -p "min/$t"
  "$BIN/$t" -merge=1 -rss_limit_mb=2048 -timeout=10 "min/$t" "work/$t" >> "$LOGS/cmin.log" 2>&1
  rm -rf "corpus/$t" && mv "min/$t" "corpus/$t"
done
rm -rf work min
./corpus.sh pack
