//! Writes the fuzz corpus's seed extracts: a tiny OSM PBF (two buildings, a
//! crossing of two streets and a tagged node) built with the library's own
//! writer, small enough that the `pbf` target runs fast, and the same with
//! its blobs stored raw instead of zlib-compressed, so that the fuzzer's
//! changes reach the primitive blocks instead of failing zlib's checksum.
//! `fuzz/make-seeds.sh` calls it: `cargo run --example fuzz_seeds -- DIR`.

use osmpbfreader::fileformat::{Blob, BlobHeader};
use protobuf::Message;
use std::io::Read;
use wayglass::frame::LatLon;
use wayglass::map::osm::OsmBuilder;
use wayglass::map::pbf::encode_pbf;

/// The file with each zlib blob stored raw (the format allows both).
fn raw_blobs(pbf: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut pos = 0;
    while pos + 4 <= pbf.len() {
        let n = u32::from_be_bytes([pbf[pos], pbf[pos + 1], pbf[pos + 2], pbf[pos + 3]]) as usize;
        let mut header = BlobHeader::parse_from_bytes(&pbf[pos + 4..pos + 4 + n]).unwrap();
        let body_at = pos + 4 + n;
        let size = header.datasize() as usize;
        let mut blob = Blob::parse_from_bytes(&pbf[body_at..body_at + size]).unwrap();
        if let Some(z) = blob.zlib_data.take() {
            let mut raw = Vec::new();
            flate2::read::ZlibDecoder::new(z.as_slice())
                .read_to_end(&mut raw)
                .unwrap();
            blob.raw_size = None;
            blob.raw = Some(raw);
        }
        let body = blob.write_to_bytes().unwrap();
        header.datasize = Some(body.len() as i32);
        let head = header.write_to_bytes().unwrap();
        out.extend_from_slice(&(head.len() as u32).to_be_bytes());
        out.extend_from_slice(&head);
        out.extend_from_slice(&body);
        pos = body_at + size;
    }
    out
}

fn main() -> std::io::Result<()> {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| ".".into()));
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
    let pbf = encode_pbf(&b.finish());
    std::fs::write(dir.join("tiny.osm.pbf"), &pbf)?;
    std::fs::write(dir.join("tiny-raw.osm.pbf"), raw_blobs(&pbf))
}
