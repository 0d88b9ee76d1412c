//! OSM files as people have them: `.osm.pbf`, `.osm` XML, and XML
//! compressed with gzip (`.osm.gz`) or bzip2 (`.osm.bz2`).
//!
//! Takes a file (or its bytes) and gives [`OsmData`] and the
//! [`OsmFormat`] it was in. The format is told from the content, never
//! from the name: gzip and bzip2 by their magic bytes, XML by its first
//! `<` (after a byte-order mark and white space), anything else is read
//! as PBF. Compressed XML is decompressed as it is parsed, never held
//! whole, and refused past [`crate::limits::MAX_OSM_XML_BYTES`]
//! decompressed.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use super::osm::OsmData;
use super::{pbf, xml};

/// The formats an OSM file may be in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum OsmFormat {
    /// OSM PBF (`.osm.pbf`).
    Pbf,
    /// OSM XML (`.osm`).
    Xml,
    /// OSM XML compressed with gzip (`.osm.gz`).
    XmlGz,
    /// OSM XML compressed with bzip2 (`.osm.bz2`).
    XmlBz2,
}

impl std::fmt::Display for OsmFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            OsmFormat::Pbf => "OSM PBF",
            OsmFormat::Xml => "OSM XML",
            OsmFormat::XmlGz => "OSM XML, gzip-compressed",
            OsmFormat::XmlBz2 => "OSM XML, bzip2-compressed",
        })
    }
}

/// What went wrong reading an OSM file.
#[derive(Debug, thiserror::Error)]
pub enum OsmFileError {
    /// The file could not be read, or is past its limit.
    #[error(transparent)]
    Read(#[from] crate::limits::ReadError),
    /// A PBF file that is broken.
    #[error(transparent)]
    Pbf(#[from] pbf::PbfError),
    /// An XML file (compressed or not) that is broken.
    #[error("{path} is not a valid {format} file: {source}")]
    Xml {
        /// The file (or `<memory>`).
        path: String,
        /// The format it was read as.
        format: OsmFormat,
        /// What is wrong, and where.
        source: xml::XmlError,
    },
    /// Compressed data that is broken, or decompresses past the limit.
    #[error("{path}: the {format} data cannot be decompressed: {reason}")]
    Decompress {
        /// The file (or `<memory>`).
        path: String,
        /// The format it was read as.
        format: OsmFormat,
        /// What is wrong.
        reason: String,
    },
}

/// Tells the format of an OSM file from its first bytes.
///
/// ```
/// use wayglass::map::osm_file::{detect_format, OsmFormat};
/// assert_eq!(detect_format(b"\xef\xbb\xbf <?xml version='1.0'?><osm/>"), OsmFormat::Xml);
/// assert_eq!(detect_format(&[0x1f, 0x8b, 8, 0]), OsmFormat::XmlGz);
/// assert_eq!(detect_format(b"BZh91AY&SY"), OsmFormat::XmlBz2);
/// assert_eq!(detect_format(&[0, 0, 0, 13, 10, 9]), OsmFormat::Pbf);
/// ```
pub fn detect_format(head: &[u8]) -> OsmFormat {
    if head.starts_with(&[0x1f, 0x8b]) {
        return OsmFormat::XmlGz;
    }
    if head.starts_with(b"BZh") {
        return OsmFormat::XmlBz2;
    }
    let text = head.strip_prefix(b"\xef\xbb\xbf").unwrap_or(head);
    match text.iter().find(|b| !b.is_ascii_whitespace()) {
        Some(b'<') => OsmFormat::Xml,
        _ => OsmFormat::Pbf,
    }
}

/// Reads an OSM file in any of the [`OsmFormat`]s.
pub fn read_osm(path: &Path) -> Result<(OsmData, OsmFormat), OsmFileError> {
    let bytes = crate::limits::read_file(path, crate::limits::MAX_OSM_BYTES, "an OSM extract")?;
    parse_osm_named(&bytes, &path.display().to_string())
}

/// Reads the bytes of an OSM file in any of the [`OsmFormat`]s.
pub fn parse_osm(bytes: &[u8]) -> Result<(OsmData, OsmFormat), OsmFileError> {
    parse_osm_named(bytes, "<memory>")
}

fn parse_osm_named(bytes: &[u8], name: &str) -> Result<(OsmData, OsmFormat), OsmFileError> {
    let format = detect_format(&bytes[..bytes.len().min(64)]);
    let data = match format {
        OsmFormat::Pbf => pbf::parse_pbf(bytes).map_err(|e| e.in_file(name))?,
        OsmFormat::Xml => xml_from(bytes, name, format)?,
        OsmFormat::XmlGz => xml_from(
            Limited::new(flate2::read::MultiGzDecoder::new(bytes)),
            name,
            format,
        )?,
        OsmFormat::XmlBz2 => xml_from(
            Limited::new(bzip2::read::MultiBzDecoder::new(bytes)),
            name,
            format,
        )?,
    };
    Ok((data, format))
}

/// Parses XML from `input`, telling a decompression failure (which the
/// XML reader sees as an I/O error) from broken XML.
fn xml_from(input: impl Read, name: &str, format: OsmFormat) -> Result<OsmData, OsmFileError> {
    let mut input = BufReader::with_capacity(64 * 1024, input);
    // A compressed stream must hold XML: a first read says whether it
    // decompresses at all, and what it holds.
    let head = input.fill_buf().map_err(|e| OsmFileError::Decompress {
        path: name.to_owned(),
        format,
        reason: e.to_string(),
    })?;
    if format != OsmFormat::Xml && !head.is_empty() && detect_format(head) != OsmFormat::Xml {
        return Err(OsmFileError::Decompress {
            path: name.to_owned(),
            format,
            reason: "it decompresses to something other than XML".into(),
        });
    }
    xml::parse_osm_xml(input).map_err(|source| {
        if source.from_input {
            OsmFileError::Decompress {
                path: name.to_owned(),
                format,
                reason: format!("{} (at byte {} of the XML)", source.reason, source.offset),
            }
        } else {
            OsmFileError::Xml {
                path: name.to_owned(),
                format,
                source,
            }
        }
    })
}

/// A decompressing reader that fails past
/// [`crate::limits::MAX_OSM_XML_BYTES`] (a zip bomb).
struct Limited<R> {
    inner: R,
    read: u64,
}

impl<R> Limited<R> {
    fn new(inner: R) -> Self {
        Self { inner, read: 0 }
    }
}

impl<R: Read> Read for Limited<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.read += n as u64;
        if self.read > crate::limits::MAX_OSM_XML_BYTES {
            return Err(std::io::Error::other(format!(
                "it decompresses to more than {} bytes, the limit for OSM XML (wayglass::limits)",
                crate::limits::MAX_OSM_XML_BYTES
            )));
        }
        Ok(n)
    }
}
