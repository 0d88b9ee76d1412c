//! Reader of OpenStreetMap PBF extracts (`.osm.pbf`).
//!
//! Takes the bytes of a PBF file and gives [`OsmData`]. The protobuf schema
//! and its generated types come from `osmpbfreader`; the framing and the
//! decoding of primitive groups are done here because `osmpbfreader`'s own
//! iterators panic on hostile input (an `assert_eq!` on a truncated blob,
//! unchecked string-table indexing and unchecked delta sums). Here every
//! size is checked against the buffer and the format's limits before
//! anything is allocated, and every problem is an error naming the byte
//! offset of the blob where it happened.

use std::io::Read;
use std::path::Path;

use osmpbfreader::fileformat::{Blob, BlobHeader};
use osmpbfreader::osmformat::{HeaderBlock, PrimitiveBlock};
use protobuf::Message;

use super::osm::{Member, MemberKind, OsmData, OsmRelation, OsmWay, Tags};
use crate::frame::LatLon;

/// The PBF format's limit on a blob header (64 KiB).
const MAX_BLOB_HEADER: usize = 64 * 1024;
/// The PBF format's limit on a blob, compressed or not (32 MiB).
const MAX_BLOB: usize = 32 * 1024 * 1024;
/// What went wrong reading a PBF file.
#[derive(Debug, thiserror::Error)]
pub enum PbfError {
    /// The file could not be read, or is past its limit.
    #[error(transparent)]
    Read(#[from] crate::limits::ReadError),
    /// The bytes are not an OSM PBF file, or a damaged one.
    #[error("{path} is not a valid OSM PBF file: {reason} (at byte {offset})")]
    Invalid {
        /// The file (or `<memory>`).
        path: String,
        /// Byte offset of the blob where decoding failed.
        offset: usize,
        /// What is wrong.
        reason: String,
    },
}

/// Reads a PBF file from disk.
pub fn read_pbf(path: &Path) -> Result<OsmData, PbfError> {
    let bytes = crate::limits::read_file(path, crate::limits::MAX_OSM_BYTES, "an OSM extract")?;
    parse_pbf(&bytes).map_err(|e| e.in_file(&path.display().to_string()))
}

impl PbfError {
    /// The error with the file it came from named (decoding bytes names
    /// `<memory>`).
    pub fn in_file(self, path: &str) -> Self {
        match self {
            PbfError::Invalid { offset, reason, .. } => PbfError::Invalid {
                path: path.to_owned(),
                offset,
                reason,
            },
            other => other,
        }
    }
}

fn invalid(offset: usize, reason: impl Into<String>) -> PbfError {
    PbfError::Invalid {
        path: "<memory>".into(),
        offset,
        reason: reason.into(),
    }
}

/// Parses the bytes of a PBF file.
pub fn parse_pbf(bytes: &[u8]) -> Result<OsmData, PbfError> {
    let mut data = OsmData::default();
    let mut pos = 0usize;
    let mut saw_header = false;
    let mut blocks = 0usize;
    if bytes.is_empty() {
        return Err(invalid(0, "the file is empty"));
    }
    while pos < bytes.len() {
        let blob_start = pos;
        let Some(len_bytes) = bytes.get(pos..pos + 4) else {
            return Err(invalid(pos, "truncated: a blob header length is cut off"));
        };
        let header_len =
            u32::from_be_bytes([len_bytes[0], len_bytes[1], len_bytes[2], len_bytes[3]]) as usize;
        pos += 4;
        if header_len == 0 || header_len > MAX_BLOB_HEADER {
            return Err(invalid(
                blob_start,
                format!("blob header length {header_len} is outside 1..={MAX_BLOB_HEADER}"),
            ));
        }
        let Some(header_bytes) = bytes.get(pos..pos + header_len) else {
            return Err(invalid(blob_start, "truncated: the blob header is cut off"));
        };
        pos += header_len;
        let header = BlobHeader::parse_from_bytes(header_bytes)
            .map_err(|e| invalid(blob_start, format!("bad blob header: {e}")))?;
        let kind = header.type_.clone().unwrap_or_default();
        let size = header.datasize.unwrap_or(-1);
        if size < 0 || size as usize > MAX_BLOB {
            return Err(invalid(
                blob_start,
                format!("blob size {size} is outside 0..={MAX_BLOB}"),
            ));
        }
        let size = size as usize;
        let Some(blob_bytes) = bytes.get(pos..pos + size) else {
            return Err(invalid(
                blob_start,
                format!(
                    "truncated: the blob claims {size} bytes but only {} remain",
                    bytes.len() - pos
                ),
            ));
        };
        pos += size;
        match kind.as_str() {
            "OSMHeader" => {
                let raw = inflate_blob(blob_bytes, blob_start)?;
                let hb = HeaderBlock::parse_from_bytes(&raw)
                    .map_err(|e| invalid(blob_start, format!("bad header block: {e}")))?;
                for feature in &hb.required_features {
                    if !matches!(feature.as_str(), "OsmSchema-V0.6" | "DenseNodes") {
                        return Err(invalid(
                            blob_start,
                            format!("the file needs the unsupported feature {feature:?}"),
                        ));
                    }
                }
                if let Some(b) = hb.bbox.as_ref() {
                    let (l, r, t, bo) = (b.left(), b.right(), b.top(), b.bottom());
                    let sw = LatLon::new(bo as f64 * 1e-9, l as f64 * 1e-9);
                    let ne = LatLon::new(t as f64 * 1e-9, r as f64 * 1e-9);
                    if sw.is_valid() && ne.is_valid() && sw.lat < ne.lat && sw.lon < ne.lon {
                        data.bbox = Some((sw, ne));
                    }
                }
                saw_header = true;
            }
            "OSMData" => {
                if !saw_header {
                    return Err(invalid(
                        blob_start,
                        "a data blob comes before the OSMHeader",
                    ));
                }
                let raw = inflate_blob(blob_bytes, blob_start)?;
                // Counted before protobuf makes a struct of each: an empty
                // way is 2 bytes in the blob and a hundred in memory.
                let entries = count_block_entries(&raw)
                    .ok_or_else(|| invalid(blob_start, "bad primitive block framing"))?;
                if entries > MAX_BLOCK_ENTRIES {
                    return Err(invalid(
                        blob_start,
                        format!(
                            "the block holds {entries} strings and elements, more than {MAX_BLOCK_ENTRIES}"
                        ),
                    ));
                }
                let block = PrimitiveBlock::parse_from_bytes(&raw)
                    .map_err(|e| invalid(blob_start, format!("bad primitive block: {e}")))?;
                decode_block(&block, raw.len(), &mut data)
                    .map_err(|reason| invalid(blob_start, reason))?;
                blocks += 1;
            }
            // The format says unknown blob types are to be skipped.
            _ => {}
        }
    }
    if !saw_header {
        return Err(invalid(0, "no OSMHeader blob"));
    }
    if blocks == 0 {
        return Err(invalid(0, "no OSMData blobs"));
    }
    Ok(data)
}

fn inflate_blob(blob_bytes: &[u8], offset: usize) -> Result<Vec<u8>, PbfError> {
    let blob = Blob::parse_from_bytes(blob_bytes)
        .map_err(|e| invalid(offset, format!("bad blob: {e}")))?;
    if let Some(raw) = blob.raw {
        return Ok(raw);
    }
    if let Some(z) = blob.zlib_data {
        let expected = blob.raw_size.unwrap_or(-1);
        if expected < 0 || expected as usize > MAX_BLOB {
            return Err(invalid(
                offset,
                format!("uncompressed blob size {expected} is outside 0..={MAX_BLOB}"),
            ));
        }
        let expected = expected as usize;
        let mut out = Vec::with_capacity(expected);
        flate2::read::ZlibDecoder::new(z.as_slice())
            .take(expected as u64 + 1)
            .read_to_end(&mut out)
            .map_err(|e| invalid(offset, format!("corrupt zlib data: {e}")))?;
        if out.len() != expected {
            return Err(invalid(
                offset,
                format!(
                    "zlib data inflates to {} bytes, not the {expected} declared",
                    out.len()
                ),
            ));
        }
        return Ok(out);
    }
    Err(invalid(
        offset,
        "the blob uses a compression this reader does not support (only raw and zlib)",
    ))
}

/// Most string-table entries plus nodes, ways and relations (as messages;
/// dense nodes are packed arrays) in one block: writers put 8000 elements
/// in a block, and a million keeps memory per block to about 200 MB.
const MAX_BLOCK_ENTRIES: usize = 1_000_000;

/// The string-table entries and element messages of a primitive block,
/// counted from its bytes with protobuf's own reader, without decoding
/// them; `None` where the framing is broken.
fn count_block_entries(raw: &[u8]) -> Option<usize> {
    use protobuf::rt::WireType;
    use protobuf::CodedInputStream;
    let mut is = CodedInputStream::from_bytes(raw);
    let mut n = 0usize;
    // Reads a tag as (field number, wire type).
    let tag = |is: &mut CodedInputStream| -> Option<(u32, WireType)> {
        let t = is.read_raw_varint32().ok()?;
        Some((t >> 3, WireType::new(t & 7)?))
    };
    while !is.eof().ok()? {
        let (field, wire) = tag(&mut is)?;
        // 1: the string table (its field 1, the strings); 2: a group (its
        // fields 1 nodes, 3 ways, 4 relations, 5 changesets).
        let wanted: &[u32] = match (field, wire) {
            (1, WireType::LengthDelimited) => &[1],
            (2, WireType::LengthDelimited) => &[1, 3, 4, 5],
            _ => {
                is.skip_field(wire).ok()?;
                continue;
            }
        };
        let len = is.read_raw_varint64().ok()?;
        let outer = is.push_limit(len).ok()?;
        while !is.eof().ok()? {
            let (f, w) = tag(&mut is)?;
            if wanted.contains(&f) {
                n += 1;
            }
            is.skip_field(w).ok()?;
        }
        is.pop_limit(outer);
    }
    Some(n)
}

/// OSM's limit on a tag's key or value and a member's role: 255
/// characters, at most 4 bytes each.
const MAX_STRING_BYTES: usize = 255 * 4;

/// A block's string table, with a budget on what is copied out of it: a
/// reference costs a byte or two in the blob but copies its whole string,
/// so without one a 32 MiB blob could make gigabytes of strings.
struct Strings<'a> {
    table: &'a [Vec<u8>],
    budget: std::cell::Cell<usize>,
}

impl<'a> Strings<'a> {
    /// The table, allowed to copy out `budget` bytes in all.
    fn new(table: &'a [Vec<u8>], budget: usize) -> Self {
        Self {
            table,
            budget: std::cell::Cell::new(budget),
        }
    }

    fn get(&self, i: i64) -> Result<String, String> {
        let b = usize::try_from(i)
            .ok()
            .and_then(|i| self.table.get(i))
            .ok_or_else(|| {
                format!(
                    "string index {i} is outside the table of {}",
                    self.table.len()
                )
            })?;
        if b.len() > MAX_STRING_BYTES {
            return Err(format!(
                "string {i} is {} bytes, more than OSM's 255 characters",
                b.len()
            ));
        }
        let left = self.budget.get().checked_sub(b.len()).ok_or_else(|| {
            "the block's tags copy more than 8 times its size out of its string table".to_string()
        })?;
        self.budget.set(left);
        Ok(String::from_utf8_lossy(b).into_owned())
    }

    /// Tags from parallel key and value indices; a key given twice keeps
    /// its last value, deduplicated before anything is copied.
    fn tags(&self, keys: &[u32], vals: &[u32]) -> Result<Tags, String> {
        if keys.len() != vals.len() {
            return Err(format!("{} tag keys but {} values", keys.len(), vals.len()));
        }
        self.pairs(keys.iter().copied().zip(vals.iter().copied()))
    }

    fn pairs(&self, kv: impl Iterator<Item = (u32, u32)>) -> Result<Tags, String> {
        let mut idx: Vec<(u32, u32)> = kv.collect();
        // Last of each key wins: reverse, stable sort by key, keep firsts.
        idx.reverse();
        idx.sort_by_key(|&(k, _)| k);
        idx.dedup_by_key(|&mut (k, _)| k);
        let mut pairs = Vec::with_capacity(idx.len());
        for (k, v) in idx {
            pairs.push((self.get(k as i64)?, self.get(v as i64)?));
        }
        Ok(Tags::from_pairs(pairs))
    }
}

fn coord(offset: i64, granularity: i64, value: i64) -> f64 {
    (offset as i128 + granularity as i128 * value as i128) as f64 * 1e-9
}

fn add(acc: i64, delta: i64) -> Result<i64, String> {
    acc.checked_add(delta)
        .ok_or_else(|| "a delta-coded value overflows".to_string())
}

fn decode_block(
    block: &PrimitiveBlock,
    raw_bytes: usize,
    data: &mut OsmData,
) -> Result<(), String> {
    let strings = Strings::new(
        block.stringtable.s.as_slice(),
        raw_bytes.saturating_mul(8).saturating_add(1 << 20),
    );
    let gran = block.granularity() as i64;
    if gran <= 0 {
        return Err(format!("granularity {gran} is not positive"));
    }
    let (lat_off, lon_off) = (block.lat_offset(), block.lon_offset());
    let node_pos = |id: i64, lat: i64, lon: i64| -> Result<LatLon, String> {
        let ll = LatLon::new(coord(lat_off, gran, lat), coord(lon_off, gran, lon));
        if ll.is_valid() {
            Ok(ll)
        } else {
            Err(format!("node {id} has an invalid position {ll}"))
        }
    };
    for group in &block.primitivegroup {
        for n in &group.nodes {
            let id = n.id();
            data.nodes.insert(id, node_pos(id, n.lat(), n.lon())?);
            let tags = strings.tags(&n.keys, &n.vals)?;
            if !tags.is_empty() {
                data.node_tags.insert(id, tags);
            }
        }
        if let Some(dense) = group.dense.as_ref() {
            let count = dense.id.len();
            if dense.lat.len() != count || dense.lon.len() != count {
                return Err(format!(
                    "dense nodes: {count} ids, {} latitudes and {} longitudes",
                    dense.lat.len(),
                    dense.lon.len()
                ));
            }
            data.nodes.reserve(count);
            let (mut id, mut lat, mut lon) = (0i64, 0i64, 0i64);
            let mut kv = dense.keys_vals.iter();
            let has_tags = !dense.keys_vals.is_empty();
            for i in 0..count {
                id = add(id, dense.id[i])?;
                lat = add(lat, dense.lat[i])?;
                lon = add(lon, dense.lon[i])?;
                data.nodes.insert(id, node_pos(id, lat, lon)?);
                if has_tags {
                    let mut idx = Vec::new();
                    loop {
                        match kv.next() {
                            None | Some(0) => break,
                            Some(&k) => {
                                let v = kv
                                    .next()
                                    .ok_or_else(|| format!("node {id}: a tag key without value"))?;
                                idx.push((k as u32, *v as u32));
                            }
                        }
                    }
                    if !idx.is_empty() {
                        data.node_tags.insert(id, strings.pairs(idx.into_iter())?);
                    }
                }
            }
        }
        for w in &group.ways {
            let mut node_ids = Vec::with_capacity(w.refs.len());
            let mut acc = 0i64;
            for &d in &w.refs {
                acc = add(acc, d)?;
                node_ids.push(acc);
            }
            data.ways.push(OsmWay {
                id: w.id(),
                node_ids,
                tags: strings.tags(&w.keys, &w.vals)?,
            });
        }
        for r in &group.relations {
            let n = r.memids.len();
            if r.types.len() != n || r.roles_sid.len() != n {
                return Err(format!(
                    "relation {}: {n} member ids, {} types and {} roles",
                    r.id(),
                    r.types.len(),
                    r.roles_sid.len()
                ));
            }
            let mut members = Vec::with_capacity(n);
            let mut acc = 0i64;
            for i in 0..n {
                acc = add(acc, r.memids[i])?;
                let kind = match r.types[i].value() {
                    0 => MemberKind::Node,
                    1 => MemberKind::Way,
                    2 => MemberKind::Relation,
                    t => return Err(format!("relation {}: member type {t}", r.id())),
                };
                members.push(Member {
                    kind,
                    id: acc,
                    role: strings.get(r.roles_sid[i] as i64)?,
                });
            }
            data.relations.push(OsmRelation {
                id: r.id(),
                members,
                tags: strings.tags(&r.keys, &r.vals)?,
            });
        }
    }
    Ok(())
}

/// Encodes OSM data as a PBF file: one `OSMHeader` blob and one zlib
/// `OSMData` blob per 8000 elements (dense nodes, ways, relations), with
/// granularity 100 nanodegrees. Used to write test extracts and clipped
/// fixtures; [`parse_pbf`] reads it back.
pub fn encode_pbf(data: &OsmData) -> Vec<u8> {
    use osmpbfreader::fileformat::Blob;
    use osmpbfreader::osmformat::{
        relation::MemberType, DenseNodes, HeaderBBox, PrimitiveGroup, Relation, StringTable, Way,
    };
    use std::collections::HashMap;
    use std::io::Write;

    fn blob(out: &mut Vec<u8>, kind: &str, payload: &[u8]) {
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        // Writing to a Vec cannot fail.
        let _ = z.write_all(payload);
        let zlib = z.finish().unwrap_or_default();
        let mut b = Blob::new();
        b.raw_size = Some(payload.len() as i32);
        b.zlib_data = Some(zlib);
        let body = b.write_to_bytes().unwrap_or_default();
        let mut h = BlobHeader::new();
        h.type_ = Some(kind.to_owned());
        h.datasize = Some(body.len() as i32);
        let head = h.write_to_bytes().unwrap_or_default();
        out.extend_from_slice(&(head.len() as u32).to_be_bytes());
        out.extend_from_slice(&head);
        out.extend_from_slice(&body);
    }

    struct Table {
        index: HashMap<String, u32>,
        strings: Vec<Vec<u8>>,
    }
    impl Table {
        fn new() -> Self {
            // Index 0 is reserved (the dense-node tag delimiter).
            Table {
                index: HashMap::new(),
                strings: vec![Vec::new()],
            }
        }
        fn id(&mut self, s: &str) -> u32 {
            if let Some(&i) = self.index.get(s) {
                return i;
            }
            let i = self.strings.len() as u32;
            self.strings.push(s.as_bytes().to_vec());
            self.index.insert(s.to_owned(), i);
            i
        }
        fn finish(self) -> StringTable {
            let mut t = StringTable::new();
            t.s = self.strings;
            t
        }
    }
    let to_units = |deg: f64| (deg * 1e7).round() as i64;

    let mut out = Vec::new();
    let mut hb = HeaderBlock::new();
    hb.required_features = vec!["OsmSchema-V0.6".into(), "DenseNodes".into()];
    hb.writingprogram = Some("wayglass".into());
    if let Some((sw, ne)) = data.bbox {
        let mut b = HeaderBBox::new();
        b.left = Some((sw.lon * 1e9).round() as i64);
        b.right = Some((ne.lon * 1e9).round() as i64);
        b.bottom = Some((sw.lat * 1e9).round() as i64);
        b.top = Some((ne.lat * 1e9).round() as i64);
        hb.bbox = protobuf::MessageField::some(b);
    }
    blob(
        &mut out,
        "OSMHeader",
        &hb.write_to_bytes().unwrap_or_default(),
    );

    let mut node_ids: Vec<i64> = data.nodes.keys().copied().collect();
    node_ids.sort_unstable();
    const CHUNK: usize = 8000;
    let finish_block = |out: &mut Vec<u8>, table: Table, group: PrimitiveGroup| {
        let mut block = PrimitiveBlock::new();
        block.stringtable = protobuf::MessageField::some(table.finish());
        block.primitivegroup = vec![group];
        block.granularity = Some(100);
        blob(out, "OSMData", &block.write_to_bytes().unwrap_or_default());
    };
    for chunk in node_ids.chunks(CHUNK) {
        let mut table = Table::new();
        let mut dense = DenseNodes::new();
        let (mut pid, mut plat, mut plon) = (0i64, 0i64, 0i64);
        for id in chunk {
            let ll = data.nodes[id];
            let (lat, lon) = (to_units(ll.lat), to_units(ll.lon));
            dense.id.push(id - pid);
            dense.lat.push(lat - plat);
            dense.lon.push(lon - plon);
            (pid, plat, plon) = (*id, lat, lon);
            if let Some(tags) = data.node_tags.get(id) {
                for (k, v) in tags.iter() {
                    dense.keys_vals.push(table.id(k) as i32);
                    dense.keys_vals.push(table.id(v) as i32);
                }
            }
            dense.keys_vals.push(0);
        }
        let mut group = PrimitiveGroup::new();
        group.dense = protobuf::MessageField::some(dense);
        finish_block(&mut out, table, group);
    }
    for chunk in data.ways.chunks(CHUNK) {
        let mut table = Table::new();
        let mut group = PrimitiveGroup::new();
        for w in chunk {
            let mut way = Way::new();
            way.id = Some(w.id);
            for (k, v) in w.tags.iter() {
                way.keys.push(table.id(k));
                way.vals.push(table.id(v));
            }
            let mut prev = 0;
            for &n in &w.node_ids {
                way.refs.push(n - prev);
                prev = n;
            }
            group.ways.push(way);
        }
        finish_block(&mut out, table, group);
    }
    for chunk in data.relations.chunks(CHUNK) {
        let mut table = Table::new();
        let mut group = PrimitiveGroup::new();
        for r in chunk {
            let mut rel = Relation::new();
            rel.id = Some(r.id);
            for (k, v) in r.tags.iter() {
                rel.keys.push(table.id(k));
                rel.vals.push(table.id(v));
            }
            let mut prev = 0;
            for m in &r.members {
                rel.memids.push(m.id - prev);
                prev = m.id;
                rel.roles_sid.push(table.id(&m.role) as i32);
                rel.types.push(protobuf::EnumOrUnknown::new(match m.kind {
                    MemberKind::Node => MemberType::NODE,
                    MemberKind::Way => MemberType::WAY,
                    MemberKind::Relation => MemberType::RELATION,
                }));
            }
            group.relations.push(rel);
        }
        finish_block(&mut out, table, group);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn element_messages_are_counted_before_they_are_decoded() {
        // A block of one group holding 1.5 M empty ways: 3 MB that protobuf
        // would make into 1.5 M structs.
        let n = 1_500_000usize;
        let mut group = Vec::new();
        for _ in 0..n {
            group.extend_from_slice(&[0x1a, 0x00]);
        }
        let mut block = vec![0x0a, 0x02, 0x0a, 0x00]; // a table of one string
        block.push(0x12);
        let mut len = group.len();
        while len >= 0x80 {
            block.push((len as u8 & 0x7f) | 0x80);
            len >>= 7;
        }
        block.push(len as u8);
        block.extend_from_slice(&group);
        block.extend_from_slice(&[0x88, 0x01, 0x64]); // granularity 100
        assert_eq!(count_block_entries(&block), Some(n + 1));
        assert!(n + 1 > MAX_BLOCK_ENTRIES);
        // Broken framing.
        assert_eq!(count_block_entries(&[0x12, 0x05, 0x1a]), None);
        assert_eq!(count_block_entries(&[0x0f]), None);
    }

    #[test]
    fn string_table_copies_are_bounded_and_deduplicated_first() {
        let table: Vec<Vec<u8>> = vec![
            Vec::new(),
            b"name".to_vec(),
            vec![b'a'; 1000],
            b"building".to_vec(),
            b"yes".to_vec(),
            vec![b'b'; 2000],
        ];
        // A key given 10,000 times with a 1000-byte value copies it once,
        // and the last value wins.
        let strings = Strings::new(&table, 5000);
        let mut keys = vec![1u32; 10_000];
        let mut vals = vec![2u32; 10_000];
        keys.push(3);
        vals.push(4);
        vals[9_999] = 4;
        let tags = strings.tags(&keys, &vals).unwrap();
        assert_eq!(tags.get("name"), Some("yes"));
        assert_eq!(tags.get("building"), Some("yes"));
        // Distinct keys each naming the long value run out of budget.
        let strings = Strings::new(&table, 1500);
        let e = strings.tags(&[1, 3], &[2, 2]).unwrap_err();
        assert!(e.contains("8 times its size"), "{e}");
        // Past OSM's 255 characters.
        let e = Strings::new(&table, 1 << 20).get(5).unwrap_err();
        assert!(e.contains("more than OSM's 255 characters"), "{e}");
    }

    use crate::map::osm::{Member, Tags};

    fn tiny() -> OsmData {
        let mut d = OsmData::default();
        d.nodes.insert(1, LatLon::new(60.0, 25.0));
        d.nodes.insert(2, LatLon::new(60.001, 25.0));
        d.nodes.insert(5, LatLon::new(60.001, 25.001));
        d.node_tags
            .insert(5, Tags::from_pairs([("entrance", "main")]));
        d.ways.push(OsmWay {
            id: 10,
            node_ids: vec![1, 2, 5],
            tags: Tags::from_pairs([("highway", "footway"), ("name", "Äijälänpolku")]),
        });
        d.relations.push(OsmRelation {
            id: 20,
            members: vec![Member {
                kind: MemberKind::Way,
                id: 10,
                role: "outer".into(),
            }],
            tags: Tags::from_pairs([("type", "multipolygon")]),
        });
        d
    }

    #[test]
    fn encode_then_parse_round_trips() {
        let d = tiny();
        let bytes = encode_pbf(&d);
        let back = parse_pbf(&bytes).unwrap();
        assert_eq!(back.nodes.len(), 3);
        let p = back.nodes[&5];
        assert!((p.lat - 60.001).abs() < 1e-7 && (p.lon - 25.001).abs() < 1e-7);
        assert_eq!(back.node_tags[&5].get("entrance"), Some("main"));
        assert_eq!(back.ways, d.ways);
        assert_eq!(back.relations, d.relations);
    }

    #[test]
    fn every_truncation_is_an_error() {
        // PBF has no trailer: a prefix that ends between two blobs is a
        // valid, smaller file. Any other prefix must be an error.
        let bytes = encode_pbf(&tiny());
        let mut valid_prefixes = 0;
        for len in 0..bytes.len() {
            match parse_pbf(&bytes[..len]) {
                Err(e) => assert!(e.to_string().contains("not a valid OSM PBF"), "{e}"),
                Ok(d) => {
                    valid_prefixes += 1;
                    assert!(
                        d.relations.is_empty(),
                        "prefix of {len} bytes has everything"
                    );
                }
            }
        }
        // Between nodes|ways and ways|relations.
        assert_eq!(valid_prefixes, 2);
    }

    #[test]
    fn rejects_empty_and_garbage() {
        assert!(matches!(parse_pbf(&[]), Err(PbfError::Invalid { .. })));
        let e = parse_pbf(b"<?xml version='1.0'?><osm></osm>").unwrap_err();
        assert!(e.to_string().contains("not a valid OSM PBF"), "{e}");
        let e = parse_pbf(&[0, 0]).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
    }
}
