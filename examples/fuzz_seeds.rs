//! Writes the fuzz corpus's seed extract: a tiny OSM PBF (two buildings, a
//! crossing of two streets and a named, tagged node) built with the
//! library's own writer, small enough that the `pbf` target runs fast.
//! `fuzz/make-seeds.sh` calls it: `cargo run --example fuzz_seeds -- OUT`.

use wayglass::frame::LatLon;
use wayglass::map::osm::OsmBuilder;
use wayglass::map::pbf::encode_pbf;

fn main() -> std::io::Result<()> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "seed.osm.pbf".into());
    let mut b = OsmBuilder::new(LatLon::new(60.1716, 24.9443));
    b.building(
        5.0,
        5.0,
        25.0,
        20.0,
        &[("building", "yes"), ("name", "Ateneum")],
    );
    b.building(
        -30.0,
        5.0,
        -8.0,
        30.0,
        &[("building", "retail"), ("height", "12")],
    );
    b.way_at(
        &[(-50.0, 0.0), (50.0, 0.0)],
        &[("highway", "residential"), ("name", "Kaivokatu")],
    );
    b.way_at(&[(0.0, -50.0), (0.0, 50.0)], &[("highway", "footway")]);
    let n = b.node(5.0, 12.0);
    b.tag_node(n, &[("entrance", "main")]);
    std::fs::write(out, encode_pbf(&b.finish()))
}
