#!/usr/bin/env bash
# Writes valid seed files per fuzz target into fuzz/seeds/<target>/, from
# the library's own writers (a synthetic panorama folder, its cloud, a
# computed route, the default style) and hand-written pose files.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
W=./target/release/wayglass
OSM=osm_samples/helsinki-center.osm.pbf
S=fuzz/seeds
rm -rf "$S" && mkdir -p "$S"/{pbf,osm,gsv_depth,depth_png,image,ply,poses_jsonl,poses_csv,poses_colmap,poses_nvm,model_transform,gpx,geojson_route,osrm,style,pano_json}
T=$(mktemp -d)
cargo run --release --quiet --example fuzz_seeds -- "$S/pbf"
# OSM XML as JOSM and Overpass write it, and compressed.
cat > "$S/osm/josm.osm" <<'XML'
<?xml version='1.0' encoding='UTF-8'?>
<osm version='0.6' upload='false' generator='JOSM'>
  <bounds minlat='60.1700' minlon='24.9400' maxlat='60.1720' maxlon='24.9440' origin='OpenStreetMap server' />
  <node id='-1' action='modify' lat='60.1710' lon='24.9414' />
  <node id='-2' action='modify' lat='60.1712' lon='24.9425'><tag k='highway' v='crossing' /></node>
  <node id='-3' action='delete' lat='60.1714' lon='24.9440' />
  <node id='4' lat='60.1705' lon='24.9420' /><node id='5' lat='60.1705' lon='24.9430' />
  <node id='6' lat='60.1708' lon='24.9430' /><node id='7' lat='60.1708' lon='24.9420' />
  <way id='-10' action='modify'><nd ref='-1' /><nd ref='-2' /><tag k='highway' v='footway' /></way>
  <way id='11'><nd ref='4' /><nd ref='5' /><nd ref='6' /><nd ref='7' /><nd ref='4' /><tag k='building' v='yes' /><tag k='name' v='Kahvila &amp; Ravintola' /></way>
  <relation id='12'><member type='way' ref='11' role='outer' /><tag k='type' v='multipolygon' /></relation>
</osm>
XML
cat > "$S/osm/overpass.osm" <<'XML'
<?xml version="1.0" encoding="UTF-8"?>
<osm version="0.6" generator="Overpass API 0.7.62">
<note>The data included in this document is from www.openstreetmap.org.</note>
<meta osm_base="2026-12-01T00:00:00Z"/>
  <node id="1" lat="60.1710" lon="24.9414"/>
  <node id="2" lat="60.1712" lon="24.9425"/>
  <node id="3" lat="60.1711" lon="24.9430"/>
  <way id="10"><nd ref="1"/><nd ref="2"/><nd ref="3"/><tag k="highway" v="residential"/><tag k="name" v="Kaivokatu"/></way>
</osm>
XML
gzip -9 -c "$S/osm/josm.osm" > "$S/osm/josm.osm.gz"
bzip2 -9 -c "$S/osm/overpass.osm" > "$S/osm/overpass.osm.bz2"
cp "$(ls "$S"/pbf/* | head -1)" "$S/osm/"
$W pano synth --osm $OSM --at 60.1712,24.9418 --size 64x32 --depth-size 32x16 --out "$T/p" >/dev/null 2>&1
cp "$T/p/depth.gsv.txt" "$S/gsv_depth/"
cp "$T/p/depth.png" "$T/p/truth.png" "$S/depth_png/"
cp "$T/p/pano.png" "$S/image/"
python3 -c "from PIL import Image; Image.open('$T/p/pano.png').convert('RGB').save('$S/image/pano.jpg', quality=80)"
cp "$T/p/pano.json" "$S/pano_json/"
$W cloud --pano "$T/p" --out "$S/ply/pano.ply" >/dev/null 2>&1
printf 'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 2.5 0 0 255\n3 0 1 2\n' > "$S/ply/ascii.ply"
$W route --osm $OSM --from 60.1710,24.9414 --to Ateneum --out "$S/geojson_route/route.geojson" >/dev/null 2>&1
cat > "$S/gpx/route.gpx" <<'GPX'
<?xml version="1.0"?>
<gpx version="1.1" creator="wayglass"><trk><trkseg>
<trkpt lat="60.1710" lon="24.9414"/><trkpt lat="60.1712" lon="24.9425"/><trkpt lat="60.1714" lon="24.9440"/>
</trkseg></trk></gpx>
GPX
echo '{"code":"Ok","routes":[{"geometry":"ce`nJ{evwCg@cE","distance":80}]}' > "$S/osrm/polyline.json"
echo '{"code":"Ok","routes":[{"geometry":{"type":"LineString","coordinates":[[24.9414,60.171],[24.944,60.1714]]}}]}' > "$S/osrm/geojson.json"
sed -n '/^```toml$/,/^```$/p' docs/overlays.md | sed '1d;$d' | awk '/^\[arrow\]/{p=1} p' > "$S/style/default.toml"
echo '{"arrow":{"colour":[1.0,0.8,0.0,1.0]},"hud":{"size_fraction":0.06}}' > "$S/style/partial.json"
cat > "$S/poses_jsonl/poses.jsonl" <<'JL'
{"t":0.0,"lat":60.1710,"lon":24.9414,"heading_deg":80.0}
{"t":0.5,"e":-20.5,"n":-7.0,"height":1.6,"yaw_deg":85.0,"pitch_deg":-4.0,"roll_deg":0.0,"accuracy_m":3.0,"heading_accuracy_deg":5.0}

{"t":1.0,"lat":60.17102,"lon":24.94145,"heading_deg":82.0,"odometry":{"t":1.0,"x":0.1,"y":0.0,"z":0.0,"qw":1.0,"qx":0.0,"qy":0.0,"qz":0.0}}
JL
printf 't,lat,lon,heading_deg\n0,60.1710,24.9414,80\n0.5,60.17101,24.94142,81\n' > "$S/poses_csv/poses.csv"
printf '# Image list with two lines of data per image:\n1 1 0 0 0 0 0 0 1 frame_000.jpg\n\n2 0.9962 0 0.0872 0 1 0 0 1 frame_001.jpg\n10.0 20.0 -1\n' > "$S/poses_colmap/images.txt"
printf 'NVM_V3\n\n2\nframe_000.jpg 1000 1 0 0 0 0 0 0 0 0\nframe_001.jpg 1000 0.9962 0 0.0872 0 1 0 0 0 0\n\n0\n' > "$S/poses_nvm/model.nvm"
echo '{"scale":2.0,"rotation_wxyz":[1,0,0,0],"translation":[5,-3,0],"frame_interval_s":0.1}' > "$S/model_transform/t.json"
echo '{"scale":1.0,"rotation_matrix":[[0,-1,0],[1,0,0],[0,0,1]],"translation":[0,0,0]}' > "$S/model_transform/m.json"
rm -rf "$T"
find "$S" -type f | sort | xargs ls -la | awk '{print $5, $9}'
