//! Limits on what wayglass reads, in one place.
//!
//! Takes nothing from the pipeline; gives every reader its bounds and the
//! bounded readers at the edges. Each limit is checked before the memory it
//! guards is allocated, and each refusal is an error that names the limit
//! (and, where a user can act on it, what to do). The "Limits" section of
//! `docs/formats.md` lists the same figures; a test checks that it quotes
//! them.
//!
//! - Files are read through [`read_file`] / [`read_text`], which refuse
//!   devices (`/dev/zero`) and stop one byte past their limit, so a FIFO
//!   or a growing file fails fast instead of growing without bound.
//! - Line formats (JSON Lines poses on stdin or in a file) go through
//!   [`BoundedLines`], which cuts a line at [`MAX_LINE_BYTES`] and reports
//!   lines that are too long or not UTF-8 without ending the stream.
//! - Values quoted in an error are cut by [`echo`] to [`ECHO_CHARS`].

use std::io::{BufRead, Read};
use std::path::Path;

/// Largest OSM extract read (the file as it is, any format), bytes: a
/// metropolitan area's extract; a larger one should be cropped (`osmium
/// extract --bbox`).
pub const MAX_OSM_BYTES: u64 = 512 * 1024 * 1024;
/// Most OSM XML a compressed file may decompress to, bytes (XML is about
/// fifteen times its PBF; it is parsed as it decompresses, never held).
pub const MAX_OSM_XML_BYTES: u64 = 4 * 1024 * 1024 * 1024;
/// Widest map: the side of the square around the origin whose nodes a map
/// keeps, metres; nodes outside it are dropped (and counted).
pub const MAX_MAP_EXTENT_M: f64 = 50_000.0;
/// Largest style file (TOML or JSON), bytes.
pub const MAX_STYLE_BYTES: u64 = 1024 * 1024;
/// Largest panorama metadata (`pano.json`), bytes.
pub const MAX_PANO_META_BYTES: u64 = 1024 * 1024;
/// Largest model transform (JSON), bytes.
pub const MAX_TRANSFORM_BYTES: u64 = 64 * 1024;
/// Largest route file (GPX, GeoJSON, OSRM JSON), bytes.
pub const MAX_ROUTE_BYTES: u64 = 64 * 1024 * 1024;
/// Largest pose file (JSON Lines, CSV, COLMAP `images.txt`, NVM), bytes.
pub const MAX_POSES_BYTES: u64 = 256 * 1024 * 1024;
/// Largest point cloud file (PLY), bytes.
pub const MAX_CLOUD_BYTES: u64 = 1024 * 1024 * 1024;
/// Most points in a cloud read from PLY (a 16384 x 8192 panorama sampled
/// every pixel is 134 M; a cloud of 32 M points is about 1 GB in memory).
pub const MAX_CLOUD_POINTS: usize = 32 * 1024 * 1024;
/// Most points a panorama's cloud samples per cell of its depth map
/// ([`crate::cloud::max_points`]): 64, an 8 x 8 block of pixels a cell.
pub const MAX_SAMPLES_PER_DEPTH_CELL: u64 = 64;
/// Largest image or depth image file (PNG, JPEG), bytes.
pub const MAX_IMAGE_BYTES: u64 = 256 * 1024 * 1024;
/// Most pixels in an image decoded (a 16384 x 8192 panorama), checked from
/// the header before decoding.
pub const MAX_IMAGE_PIXELS: u64 = 16384 * 8192;
/// Most memory one image decode may allocate, bytes (`image::Limits`).
pub const MAX_IMAGE_ALLOC_BYTES: u64 = 1024 * 1024 * 1024;
/// Longest line in a line format (a JSON Lines pose), bytes.
pub const MAX_LINE_BYTES: usize = 64 * 1024;
/// Widest or tallest frame rendered, pixels.
pub const MAX_FRAME_SIDE: u32 = 8192;
/// Most pixels in a frame rendered (4096 x 4096; 4K UHD fits). With its
/// depth and multisampled targets a frame costs about 20 bytes a pixel.
pub const MAX_FRAME_PIXELS: u64 = 4096 * 4096;
/// Most vertices in a given route's line (GPX, GeoJSON, OSRM).
pub const MAX_ROUTE_VERTICES: usize = 20_000;
/// Longest given route, metres.
pub const MAX_ROUTE_LENGTH_M: f64 = 50_000.0;
/// How far outside the map's box a given route's points may lie, metres.
pub const MAX_ROUTE_OUTSIDE_MAP_M: f64 = 1_000.0;
/// Most poses read from one file into memory.
pub const MAX_POSES: usize = 1_000_000;
/// Most characters of an offending value quoted in an error.
pub const ECHO_CHARS: usize = 80;

/// A read refused or failed at the edge.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is past the reader's limit.
    #[error("{path} is more than {max} bytes, the limit for {what} (wayglass::limits)")]
    TooLarge {
        /// The file.
        path: String,
        /// What it was read as.
        what: &'static str,
        /// The limit, bytes.
        max: u64,
    },
    /// The file is not UTF-8 text.
    #[error("{path} is not UTF-8 text (at byte {offset})")]
    NotUtf8 {
        /// The file.
        path: String,
        /// Where the first invalid byte is.
        offset: usize,
    },
}

/// Reads a whole file of at most `max_bytes`, reading no more than one byte
/// past the limit whatever the file is (a FIFO, a growing file); devices
/// (`/dev/zero`) are refused before reading.
pub fn read_file(path: &Path, max_bytes: u64, what: &'static str) -> Result<Vec<u8>, ReadError> {
    let file = open_file(path)?;
    let name = path_name(path);
    let io = |source| ReadError::Io {
        path: name.clone(),
        source,
    };
    let len = file.metadata().map_err(io)?.len();
    let too_large = || ReadError::TooLarge {
        path: name.clone(),
        what,
        max: max_bytes,
    };
    if len > max_bytes {
        return Err(too_large());
    }
    let mut out = Vec::with_capacity(len as usize);
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(io)?;
    if out.len() as u64 > max_bytes {
        return Err(too_large());
    }
    Ok(out)
}

/// Whether a file is a character or block device (`/dev/zero`,
/// `/dev/urandom`, a disk): endless or huge, never a file to read whole.
#[cfg(unix)]
fn is_device(meta: &std::fs::Metadata) -> bool {
    use std::os::unix::fs::FileTypeExt;
    meta.file_type().is_char_device() || meta.file_type().is_block_device()
}

#[cfg(not(unix))]
fn is_device(_meta: &std::fs::Metadata) -> bool {
    false
}

/// Opens a file to read as a stream (with [`BoundedLines`]), refusing
/// folders and devices as [`read_file`] does.
pub fn open_file(path: &Path) -> Result<std::fs::File, ReadError> {
    let name = path_name(path);
    let io = |source| ReadError::Io {
        path: name.clone(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    let why = if meta.is_dir() {
        "it is a folder, not a file"
    } else if is_device(&meta) {
        "it is a device, not a file"
    } else {
        return std::fs::File::open(path).map_err(io);
    };
    Err(io(std::io::Error::other(why)))
}

/// [`read_file`] for UTF-8 text.
pub fn read_text(path: &Path, max_bytes: u64, what: &'static str) -> Result<String, ReadError> {
    let bytes = read_file(path, max_bytes, what)?;
    String::from_utf8(bytes).map_err(|e| ReadError::NotUtf8 {
        path: path_name(path),
        offset: e.utf8_error().valid_up_to(),
    })
}

/// A path as errors quote it, cut by [`echo`].
fn path_name(path: &Path) -> String {
    echo(&path.display().to_string())
}

/// A value for an error message: at most [`ECHO_CHARS`] characters, then
/// "..." and how many were left out.
pub fn echo(value: &str) -> String {
    match value.char_indices().nth(ECHO_CHARS) {
        None => value.to_string(),
        Some((cut, _)) => {
            let rest = value[cut..].chars().count();
            format!("{}... ({rest} more characters)", &value[..cut])
        }
    }
}

/// An error message for a person: each word longer than [`ECHO_CHARS`] is
/// cut by [`echo`], and the whole to at most eight times that.
///
/// ```
/// let m = wayglass::limits::clip_message(&format!("bad name {}", "x".repeat(10_000)));
/// assert!(m.len() < 200 && m.starts_with("bad name xxx"), "{m}");
/// ```
pub fn clip_message(message: &str) -> String {
    let mut out = String::new();
    for (i, word) in message.split(' ').enumerate() {
        if i > 0 {
            out.push(' ');
        }
        out.push_str(&echo(word));
    }
    let cap = 8 * ECHO_CHARS;
    match out.char_indices().nth(cap) {
        None => out,
        Some((cut, _)) => format!("{}... (cut)", &out[..cut]),
    }
}

/// Decodes an image (PNG or JPEG, by its bytes), refusing before decoding
/// one larger than [`MAX_IMAGE_PIXELS`] or whose decoding would allocate
/// more than [`MAX_IMAGE_ALLOC_BYTES`].
pub fn decode_image(bytes: &[u8]) -> Result<image::DynamicImage, String> {
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| e.to_string())
    };
    let (w, h) = reader()?.into_dimensions().map_err(|e| e.to_string())?;
    if w as u64 * h as u64 > MAX_IMAGE_PIXELS {
        return Err(format!(
            "{w} x {h} is more than {MAX_IMAGE_PIXELS} pixels (limits::MAX_IMAGE_PIXELS)"
        ));
    }
    let mut r = reader()?;
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(MAX_IMAGE_ALLOC_BYTES);
    r.limits(limits);
    r.decode().map_err(|e| e.to_string())
}

/// Reads and decodes an image file within [`MAX_IMAGE_BYTES`] and
/// [`decode_image`]'s limits.
pub fn read_image(path: &Path) -> Result<image::DynamicImage, ReadError> {
    let bytes = read_file(path, MAX_IMAGE_BYTES, "an image")?;
    decode_image(&bytes).map_err(|reason| ReadError::Io {
        path: path_name(path),
        source: std::io::Error::other(format!("not a readable image: {reason}")),
    })
}

/// Reads an image and scales it, as it is decoded, to at most `max_w` x
/// `max_h` pixels: each side larger than its bound is averaged down to it
/// (an area average, colours weighed by their alpha); a side within it is
/// kept. A 16384 x 8192 background for a 1280 x 720 frame (stretched to
/// the frame anyway) thus never holds its full size: a PNG is decoded a
/// row at a time; another format is decoded whole (an 8-bit RGB JPEG of
/// that size is 400 MB) and averaged from that. An image within the
/// bounds is [`read_image`]'s, as it is.
pub fn read_image_fitted(
    path: &Path,
    max_w: u32,
    max_h: u32,
) -> Result<image::RgbaImage, ReadError> {
    let bytes = read_file(path, MAX_IMAGE_BYTES, "an image")?;
    fit_image(&bytes, max_w.max(1), max_h.max(1)).map_err(|reason| ReadError::Io {
        path: path_name(path),
        source: std::io::Error::other(format!("not a readable image: {reason}")),
    })
}

/// [`read_image_fitted`] on an image's bytes.
fn fit_image(bytes: &[u8], max_w: u32, max_h: u32) -> Result<image::RgbaImage, String> {
    let (w, h) = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| e.to_string())?
        .into_dimensions()
        .map_err(|e| e.to_string())?;
    if w <= max_w && h <= max_h {
        return Ok(decode_image(bytes)?.into_rgba8());
    }
    if w as u64 * h as u64 > MAX_IMAGE_PIXELS {
        return Err(format!(
            "{w} x {h} is more than {MAX_IMAGE_PIXELS} pixels (limits::MAX_IMAGE_PIXELS)"
        ));
    }
    let mut avg = RowAverager::new((w, h), (w.min(max_w), h.min(max_h)));
    if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        if let Some(done) = fit_png_by_rows(bytes, &mut avg)? {
            return Ok(done);
        }
        avg = RowAverager::new((w, h), (w.min(max_w), h.min(max_h)));
    }
    let img = decode_image(bytes)?;
    match img.as_rgb8() {
        Some(rgb) => {
            let mut row = vec![0u8; 4 * w as usize];
            for src in rgb.rows() {
                for (d, p) in row.chunks_exact_mut(4).zip(src) {
                    d.copy_from_slice(&[p[0], p[1], p[2], 255]);
                }
                avg.push(&row);
            }
        }
        None => {
            let rgba = img.into_rgba8();
            for y in 0..h {
                let start = (y * w * 4) as usize;
                avg.push(&rgba.as_raw()[start..start + 4 * w as usize]);
            }
        }
    }
    Ok(avg.finish())
}

/// A PNG averaged row by row into `avg`; `None` for an interlaced one
/// (its rows come in passes), which is decoded whole instead.
fn fit_png_by_rows(
    bytes: &[u8],
    avg: &mut RowAverager,
) -> Result<Option<image::RgbaImage>, String> {
    let mut decoder = png::Decoder::new_with_limits(
        std::io::Cursor::new(bytes),
        png::Limits {
            bytes: MAX_IMAGE_ALLOC_BYTES as usize,
        },
    );
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().map_err(|e| e.to_string())?;
    if reader.info().interlaced {
        return Ok(None);
    }
    let w = reader.info().width as usize;
    let (colour, _) = reader.output_color_type();
    let mut rgba = vec![0u8; 4 * w];
    while let Some(row) = reader.next_row().map_err(|e| e.to_string())? {
        let data = row.data();
        let channels = colour.samples();
        if data.len() < channels * w {
            return Err("a PNG row is shorter than its width".into());
        }
        for (d, p) in rgba.chunks_exact_mut(4).zip(data.chunks_exact(channels)) {
            d.copy_from_slice(&match p {
                [g] => [*g, *g, *g, 255],
                [g, a] => [*g, *g, *g, *a],
                [r, g, b] => [*r, *g, *b, 255],
                [r, g, b, a] => [*r, *g, *b, *a],
                _ => [0; 4],
            });
        }
        avg.push(&rgba);
    }
    Ok(Some(
        std::mem::replace(avg, RowAverager::new((1, 1), (1, 1))).finish(),
    ))
}

/// Averages rows of RGBA8 pixels, as they come, into a smaller image:
/// each source pixel goes to the target pixel its position falls in, its
/// colour weighed by its alpha.
struct RowAverager {
    src: (u32, u32),
    out: image::RgbaImage,
    /// Sums of the target row being filled: colour times alpha, alpha,
    /// and the source pixels, per target pixel.
    sums: Vec<[u64; 5]>,
    /// The source rows seen, and the target row they fill.
    y: u32,
    target_row: u32,
}

impl RowAverager {
    fn new(src: (u32, u32), dst: (u32, u32)) -> Self {
        Self {
            src,
            out: image::RgbaImage::new(dst.0, dst.1),
            sums: vec![[0; 5]; dst.0 as usize],
            y: 0,
            target_row: 0,
        }
    }

    /// The next source row (4 bytes a pixel, the source's width).
    fn push(&mut self, row: &[u8]) {
        let (sw, sh) = self.src;
        let (tw, th) = self.out.dimensions();
        if self.y >= sh {
            return;
        }
        let ty = (self.y as u64 * th as u64 / sh as u64) as u32;
        if ty != self.target_row {
            self.flush();
            self.target_row = ty;
        }
        for (x, p) in row.chunks_exact(4).take(sw as usize).enumerate() {
            let tx = (x as u64 * tw as u64 / sw as u64) as usize;
            let a = u64::from(p[3]);
            let s = &mut self.sums[tx];
            s[0] += u64::from(p[0]) * a;
            s[1] += u64::from(p[1]) * a;
            s[2] += u64::from(p[2]) * a;
            s[3] += a;
            s[4] += 1;
        }
        self.y += 1;
    }

    /// Writes the target row being filled and clears the sums.
    fn flush(&mut self) {
        if self.target_row >= self.out.height() {
            return;
        }
        for (x, s) in self.sums.iter_mut().enumerate() {
            let px = match (s[3], s[4]) {
                (0, _) | (_, 0) => [0; 4],
                (a, n) => [
                    ((s[0] + a / 2) / a) as u8,
                    ((s[1] + a / 2) / a) as u8,
                    ((s[2] + a / 2) / a) as u8,
                    ((a + n / 2) / n) as u8,
                ],
            };
            self.out
                .put_pixel(x as u32, self.target_row, image::Rgba(px));
            *s = [0; 5];
        }
    }

    /// The averaged image.
    fn finish(mut self) -> image::RgbaImage {
        self.flush();
        self.out
    }
}

/// One line from [`BoundedLines`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Line {
    /// A line of UTF-8 text, without its line ending.
    Text(String),
    /// A line longer than the limit; its bytes were skipped.
    TooLong {
        /// The line's length, bytes.
        bytes: usize,
        /// The limit it is past, bytes.
        max: usize,
    },
    /// A line that is not UTF-8.
    NotUtf8,
}

impl Line {
    /// The line's text, or why it has none (for a warning or an error that
    /// adds where).
    pub fn into_text(self) -> Result<String, String> {
        match self {
            Line::Text(t) => Ok(t),
            Line::TooLong { bytes, max } => Err(format!(
                "the line is {bytes} bytes, more than {max} (limits::MAX_LINE_BYTES)"
            )),
            Line::NotUtf8 => Err("the line is not UTF-8".to_string()),
        }
    }
}

/// Lines of a reader, each at most `max_bytes`, never holding more than
/// that in memory: a line past the limit, or one that is not UTF-8, is
/// reported as such and the stream goes on with the next line.
pub struct BoundedLines<R> {
    reader: R,
    max_bytes: usize,
    done: bool,
}

impl<R: BufRead> BoundedLines<R> {
    /// Lines of `reader`, each at most `max_bytes`.
    pub fn new(reader: R, max_bytes: usize) -> Self {
        Self {
            reader,
            max_bytes,
            done: false,
        }
    }
}

impl<R: BufRead> Iterator for BoundedLines<R> {
    type Item = std::io::Result<Line>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let mut buf = Vec::new();
        let mut len = 0usize;
        let mut ended = false;
        loop {
            let chunk = match self.reader.fill_buf() {
                Ok(c) => c,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            };
            if chunk.is_empty() {
                self.done = true;
                break;
            }
            let (take, newline) = match chunk.iter().position(|&b| b == b'\n') {
                Some(i) => (i, true),
                None => (chunk.len(), false),
            };
            if len + take <= self.max_bytes {
                buf.extend_from_slice(&chunk[..take]);
            }
            len += take;
            self.reader.consume(take + usize::from(newline));
            if newline {
                ended = true;
                break;
            }
        }
        if !ended && len == 0 {
            return None;
        }
        if len > self.max_bytes {
            return Some(Ok(Line::TooLong {
                bytes: len,
                max: self.max_bytes,
            }));
        }
        if buf.last() == Some(&b'\r') {
            buf.pop();
        }
        Some(Ok(match String::from_utf8(buf) {
            Ok(s) => Line::Text(s),
            Err(_) => Line::NotUtf8,
        }))
    }
}

/// An error with its causes, `: `-joined (whole: a caller quoting it to a
/// person cuts it with [`clip_message`]).
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(input: &[u8], max: usize) -> Vec<Line> {
        BoundedLines::new(std::io::BufReader::with_capacity(4, input), max)
            .map(|l| l.unwrap())
            .collect()
    }

    #[test]
    fn bounded_lines_split_cut_and_report() {
        let got = lines(b"ab\r\n\ncdefgh\n\xff\xfe\nlast", 4);
        assert_eq!(
            got,
            vec![
                Line::Text("ab".into()),
                Line::Text(String::new()),
                Line::TooLong { bytes: 6, max: 4 },
                Line::NotUtf8,
                Line::Text("last".into()),
            ]
        );
        assert_eq!(lines(b"", 4), vec![]);
        assert_eq!(lines(b"x\n", 4), vec![Line::Text("x".into())]);
    }

    #[test]
    fn the_docs_quote_the_limits() {
        let doc = include_str!("../docs/formats.md");
        let start = doc.find("## Limits").expect("a Limits section");
        let end = doc[start + 3..]
            .find("\n## ")
            .map_or(doc.len(), |e| start + 3 + e);
        let section = &doc[start..end];
        let mib = |b: u64| format!("{} MiB", b / (1024 * 1024));
        for quoted in [
            mib(MAX_OSM_BYTES),
            format!("{} GiB of XML", MAX_OSM_XML_BYTES >> 30),
            format!("{} km square", MAX_MAP_EXTENT_M / 1000.0),
            mib(MAX_STYLE_BYTES),
            mib(MAX_PANO_META_BYTES),
            format!("{} a file", mib(MAX_IMAGE_BYTES)),
            "16384 x 8192 pixels".to_string(),
            format!("{} GiB of decoding", MAX_IMAGE_ALLOC_BYTES >> 30),
            format!("{} GiB, 33,554,432 points", MAX_CLOUD_BYTES >> 30),
            format!("{} a file, 1,000,000 poses", mib(MAX_POSES_BYTES)),
            format!("a line {} KiB", MAX_LINE_BYTES / 1024),
            format!("{} KiB", MAX_TRANSFORM_BYTES / 1024),
            format!(
                "{}, 20,000 points, {} km long",
                mib(MAX_ROUTE_BYTES),
                MAX_ROUTE_LENGTH_M / 1000.0
            ),
            format!("within {} km", MAX_ROUTE_OUTSIDE_MAP_M / 1000.0),
            format!("{MAX_FRAME_SIDE} a side, 4096 x 4096 pixels"),
            format!("at most {ECHO_CHARS} characters"),
        ] {
            assert!(
                section.contains(&quoted),
                "docs/formats.md's Limits lack {quoted:?}"
            );
        }
        assert_eq!(MAX_CLOUD_POINTS, 33_554_432);
        assert_eq!(MAX_POSES, 1_000_000);
        assert_eq!(MAX_ROUTE_VERTICES, 20_000);
        assert_eq!(MAX_FRAME_PIXELS, 4096 * 4096);
        assert_eq!(MAX_IMAGE_PIXELS, 16384 * 8192);
    }

    #[test]
    fn echo_cuts_long_values_at_a_char_boundary() {
        assert_eq!(echo("short"), "short");
        let long = "ä".repeat(100);
        let e = echo(&long);
        assert!(e.starts_with(&"ä".repeat(ECHO_CHARS)));
        assert!(e.ends_with("... (20 more characters)"), "{e}");
    }

    #[test]
    fn read_file_refuses_devices_and_stops_past_its_limit() {
        for dev in ["/dev/zero", "/dev/urandom"] {
            let err = read_file(Path::new(dev), 1000, "a test").unwrap_err();
            assert!(err.to_string().contains("a device, not a file"), "{err}");
            assert!(open_file(Path::new(dev)).is_err());
        }
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("a.txt");
        std::fs::write(&f, "hello").unwrap();
        assert_eq!(read_text(&f, 5, "a test").unwrap(), "hello");
        assert!(matches!(
            read_text(&f, 4, "a test"),
            Err(ReadError::TooLarge { .. })
        ));
        std::fs::write(&f, b"he\xffllo").unwrap();
        assert!(matches!(
            read_text(&f, 10, "a test"),
            Err(ReadError::NotUtf8 { offset: 2, .. })
        ));
        assert!(matches!(
            read_file(dir.path(), 10, "a test"),
            Err(ReadError::Io { .. })
        ));
        // A FIFO that never ends: read to one byte past the limit.
        let fifo = dir.path().join("fifo");
        if std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .is_ok_and(|s| s.success())
        {
            let writer = {
                let fifo = fifo.clone();
                std::thread::spawn(move || {
                    use std::io::Write;
                    if let Ok(mut f) = std::fs::OpenOptions::new().write(true).open(&fifo) {
                        // Stops when the reader closes its end.
                        while f.write_all(&[b'x'; 4096]).is_ok() {}
                    }
                })
            };
            let err = read_file(&fifo, 10_000, "a test").unwrap_err();
            assert!(
                matches!(err, ReadError::TooLarge { max: 10_000, .. }),
                "{err}"
            );
            writer.join().unwrap();
        }
    }
}
