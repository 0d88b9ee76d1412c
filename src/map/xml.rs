//! Reader of OpenStreetMap XML (`.osm`: JOSM's files, the Overpass API's
//! answers, the website's export).
//!
//! Takes a byte stream and gives the same [`OsmData`] as the PBF reader
//! ([`super::pbf`]). The stream is read element by element (quick-xml), so
//! a decompressed file is never held whole in memory. What it reads:
//! `<bounds>` (the union of all of them, as the header's box), `<node>`
//! with `id`, `lat`, `lon` and its `<tag>`s, `<way>` with its `<nd ref>`s
//! and tags, `<relation>` with its `<member type ref role>`s and tags.
//! Elements marked `action="delete"` (JOSM) or `visible="false"` (history
//! files) are left out; other elements (`<note>`, `<meta>`, `<changeset>`)
//! are skipped. Every problem is an error naming the byte offset (of the
//! decompressed XML) where it was found.

use std::io::BufRead;

use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

use super::osm::{Member, MemberKind, OsmData, OsmRelation, OsmWay, Tags};
use crate::frame::LatLon;

/// What is wrong with an OSM XML stream.
#[derive(Debug, thiserror::Error)]
#[error("{reason} (at byte {offset})")]
pub struct XmlError {
    /// Byte offset into the (decompressed) XML.
    pub offset: u64,
    /// What is wrong.
    pub reason: String,
    /// Whether the stream under the XML failed (a compressed file that is
    /// broken or past its limit), rather than the XML itself.
    pub from_input: bool,
}

/// The element being read, whose children (`tag`, `nd`, `member`) belong
/// to it.
enum Open {
    Node {
        id: i64,
        tags: Vec<(String, String)>,
    },
    Way(OsmWay, Vec<(String, String)>),
    Relation(OsmRelation, Vec<(String, String)>),
    /// An element left out (deleted, invisible) or not read.
    Skipped,
}

/// Reads OSM XML from `input`.
///
/// ```
/// let xml = r#"<?xml version="1.0"?>
/// <osm version="0.6">
///   <node id="1" lat="60.17" lon="24.94"><tag k="name" v="A &amp; B"/></node>
///   <node id="2" lat="60.171" lon="24.941"/>
///   <way id="10"><nd ref="1"/><nd ref="2"/><tag k="highway" v="footway"/></way>
/// </osm>"#;
/// let data = wayglass::map::xml::parse_osm_xml(xml.as_bytes()).unwrap();
/// assert_eq!(data.nodes.len(), 2);
/// assert_eq!(data.node_tags[&1].get("name"), Some("A & B"));
/// assert_eq!(data.ways[0].node_ids, vec![1, 2]);
/// ```
pub fn parse_osm_xml<R: BufRead>(input: R) -> Result<OsmData, XmlError> {
    let mut reader = Reader::from_reader(input);
    reader.config_mut().expand_empty_elements = true;
    let mut data = OsmData::default();
    let mut buf = Vec::new();
    // The element names open above the current one.
    let mut depth: Vec<Vec<u8>> = Vec::new();
    let mut open: Option<Open> = None;
    let mut seen_root = false;
    loop {
        let at = reader.buffer_position();
        let event = reader.read_event_into(&mut buf).map_err(|e| match e {
            quick_xml::Error::Io(io) => XmlError {
                offset: reader.buffer_position(),
                reason: io.to_string(),
                from_input: true,
            },
            e => XmlError {
                offset: reader.error_position(),
                reason: format!("not well-formed XML: {e}"),
                from_input: false,
            },
        })?;
        let err = |reason: String| XmlError {
            offset: at,
            reason,
            from_input: false,
        };
        match event {
            Event::Start(e) => {
                let name = e.name().as_ref().to_vec();
                match depth.len() {
                    0 => {
                        if name != b"osm" {
                            return Err(err(format!(
                                "the root element is <{}>, not <osm>: not an OSM XML file",
                                String::from_utf8_lossy(&name)
                            )));
                        }
                        seen_root = true;
                    }
                    1 => open = Some(start_element(&e, &name, &mut data).map_err(err)?),
                    2 => child(&e, &name, open.as_mut()).map_err(err)?,
                    _ => {}
                }
                depth.push(name);
            }
            Event::End(_) => {
                depth.pop();
                if depth.len() == 1 {
                    if let Some(o) = open.take() {
                        finish_element(o, &mut data);
                    }
                }
            }
            Event::Text(t) if depth.is_empty() && t.iter().any(|b| !b.is_ascii_whitespace()) => {
                return Err(err("text outside the <osm> element".into()));
            }
            Event::Eof => break,
            _ => {}
        }
        buf.clear();
    }
    if !seen_root {
        return Err(XmlError {
            offset: reader.buffer_position(),
            reason: "no <osm> element: empty or not an OSM XML file".into(),
            from_input: false,
        });
    }
    if !depth.is_empty() {
        return Err(XmlError {
            offset: reader.buffer_position(),
            reason: format!(
                "the file ends inside <{}>: truncated",
                String::from_utf8_lossy(depth.last().map(|v| v.as_slice()).unwrap_or(b""))
            ),
            from_input: false,
        });
    }
    Ok(data)
}

/// The value of attribute `key`, unescaped; `None` when absent.
fn attr(e: &BytesStart, key: &str) -> Result<Option<String>, String> {
    for a in e.attributes() {
        let a = a.map_err(|x| format!("a broken attribute in <{}>: {x}", name_of(e)))?;
        if a.key.as_ref() == key.as_bytes() {
            let v = a
                .unescape_value()
                .map_err(|x| format!("attribute {key} of <{}>: {x}", name_of(e)))?;
            return Ok(Some(v.into_owned()));
        }
    }
    Ok(None)
}

fn name_of(e: &BytesStart) -> String {
    String::from_utf8_lossy(e.name().as_ref()).into_owned()
}

/// Attribute `key`, which must be there, parsed.
fn required<T: std::str::FromStr>(e: &BytesStart, key: &str) -> Result<T, String> {
    let v = attr(e, key)?.ok_or_else(|| format!("<{}> has no {key}", name_of(e)))?;
    v.trim()
        .parse()
        .map_err(|_| format!("<{}> has {key}=\"{v}\", which is not a number", name_of(e)))
}

/// Whether the element is left out: deleted in JOSM, or an invisible
/// version in a history file.
fn left_out(e: &BytesStart) -> Result<bool, String> {
    Ok(attr(e, "action")?.as_deref() == Some("delete")
        || attr(e, "visible")?.as_deref() == Some("false"))
}

/// An element directly inside `<osm>`.
fn start_element(e: &BytesStart, name: &[u8], data: &mut OsmData) -> Result<Open, String> {
    match name {
        b"bounds" => {
            let get = |k: &str| -> Result<f64, String> { required(e, k) };
            let sw = LatLon::new(get("minlat")?, get("minlon")?);
            let ne = LatLon::new(get("maxlat")?, get("maxlon")?);
            if !(sw.is_valid() && ne.is_valid()) {
                return Err("<bounds> outside latitude -90..90 or longitude -180..180".into());
            }
            data.bbox = Some(match data.bbox {
                None => (sw, ne),
                Some((a, b)) => (
                    LatLon::new(a.lat.min(sw.lat), a.lon.min(sw.lon)),
                    LatLon::new(b.lat.max(ne.lat), b.lon.max(ne.lon)),
                ),
            });
            Ok(Open::Skipped)
        }
        b"node" | b"way" | b"relation" if left_out(e)? => Ok(Open::Skipped),
        b"node" => {
            let id: i64 = required(e, "id")?;
            let p = LatLon::new(required(e, "lat")?, required(e, "lon")?);
            if !p.is_valid() {
                return Err(format!(
                    "node {id} at {}, {}: outside latitude -90..90 or longitude -180..180",
                    p.lat, p.lon
                ));
            }
            data.nodes.insert(id, p);
            Ok(Open::Node { id, tags: vec![] })
        }
        b"way" => Ok(Open::Way(
            OsmWay {
                id: required(e, "id")?,
                node_ids: vec![],
                tags: Tags::default(),
            },
            vec![],
        )),
        b"relation" => Ok(Open::Relation(
            OsmRelation {
                id: required(e, "id")?,
                members: vec![],
                tags: Tags::default(),
            },
            vec![],
        )),
        _ => Ok(Open::Skipped),
    }
}

/// A child of a node, way or relation.
fn child(e: &BytesStart, name: &[u8], open: Option<&mut Open>) -> Result<(), String> {
    let Some(open) = open else { return Ok(()) };
    let tag = || -> Result<(String, String), String> {
        let k = attr(e, "k")?.ok_or("a <tag> has no k")?;
        let v = attr(e, "v")?.ok_or_else(|| format!("<tag k=\"{k}\"> has no v"))?;
        Ok((k, v))
    };
    match (open, name) {
        (Open::Node { tags, .. }, b"tag")
        | (Open::Way(_, tags), b"tag")
        | (Open::Relation(_, tags), b"tag") => tags.push(tag()?),
        (Open::Way(w, _), b"nd") => w.node_ids.push(required(e, "ref")?),
        (Open::Relation(r, _), b"member") => {
            let kind = match attr(e, "type")?.as_deref() {
                Some("node") => MemberKind::Node,
                Some("way") => MemberKind::Way,
                Some("relation") => MemberKind::Relation,
                Some(other) => {
                    return Err(format!(
                        "relation {}: a member of type \"{other}\" (node, way or relation)",
                        r.id
                    ))
                }
                None => return Err(format!("relation {}: a member has no type", r.id)),
            };
            r.members.push(Member {
                kind,
                id: required(e, "ref")?,
                role: attr(e, "role")?.unwrap_or_default(),
            });
        }
        _ => {}
    }
    Ok(())
}

fn finish_element(open: Open, data: &mut OsmData) {
    match open {
        Open::Node { id, tags } => {
            if !tags.is_empty() {
                data.node_tags.insert(id, Tags::from_pairs(tags));
            }
        }
        Open::Way(mut w, tags) => {
            w.tags = Tags::from_pairs(tags);
            data.ways.push(w);
        }
        Open::Relation(mut r, tags) => {
            r.tags = Tags::from_pairs(tags);
            data.relations.push(r);
        }
        Open::Skipped => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<OsmData, XmlError> {
        parse_osm_xml(s.as_bytes())
    }

    #[test]
    fn reads_relations_bounds_and_leaves_out_deleted_elements() {
        let d = parse(
            r#"<osm version="0.6" generator="JOSM">
  <bounds minlat="60.1" minlon="24.9" maxlat="60.2" maxlon="25.0"/>
  <bounds minlat="60.0" minlon="24.95" maxlat="60.15" maxlon="25.1"/>
  <node id="1" lat="60.17" lon="24.94"/>
  <node id="-5" action="delete" lat="60.17" lon="24.94"/>
  <node id="2" lat="60.171" lon="24.941" visible="false"/>
  <way id="10"><nd ref="1"/><tag k="building" v="yes"/></way>
  <relation id="7"><member type="way" ref="10" role="outer"/><tag k="type" v="multipolygon"/></relation>
</osm>"#,
        )
        .unwrap();
        assert_eq!(d.nodes.len(), 1);
        let (sw, ne) = d.bbox.unwrap();
        assert_eq!((sw.lat, sw.lon, ne.lat, ne.lon), (60.0, 24.9, 60.2, 25.1));
        assert_eq!(d.relations[0].members[0].kind, MemberKind::Way);
        assert_eq!(d.relations[0].members[0].role, "outer");
        assert_eq!(d.relations[0].tags.get("type"), Some("multipolygon"));
    }

    #[test]
    fn broken_xml_says_what_and_where() {
        let cases = [
            ("", "no <osm> element"),
            ("<gpx></gpx>", "not <osm>"),
            ("<osm><node id=\"1\" lat=\"60\" lon=\"24\">", "truncated"),
            (
                "<osm><node id=\"1\" lat=\"north\" lon=\"24\"/></osm>",
                "not a number",
            ),
            ("<osm><node id=\"1\" lon=\"24\"/></osm>", "has no lat"),
            (
                "<osm><node id=\"1\" lat=\"95\" lon=\"24\"/></osm>",
                "outside latitude",
            ),
            ("<osm><way id=\"1\"><nd/></way></osm>", "<nd> has no ref"),
            ("<osm><way id=\"1\"><tag v=\"x\"/></way></osm>", "has no k"),
            (
                "<osm><relation id=\"1\"><member type=\"area\" ref=\"2\"/></relation></osm>",
                "of type \"area\"",
            ),
            (
                "<osm><node id=\"1\" lat=\"60\" lon=\"24\"></way></osm>",
                "not well-formed",
            ),
            ("<osm></osm>trailing", "outside the <osm>"),
        ];
        for (xml, want) in cases {
            let e = parse(xml).unwrap_err().to_string();
            assert!(e.contains(want), "{xml}: {e}");
            assert!(e.contains("at byte"), "{xml}: {e}");
        }
    }
}
