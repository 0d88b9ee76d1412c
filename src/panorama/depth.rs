//! Depth maps: per-cell depth grids and plane maps, and 16-bit depth PNGs.
//!
//! Takes a 16-bit grayscale PNG in millimetres (0 = no depth, the common
//! convention of depth datasets) or a [`PlaneDepthMap`], gives a
//! [`DepthMap`] that answers "how far along this ray" for any image
//! position.

use glam::DVec3;

use super::gsv::{PlaneDepthMap, PlaneFrame};

/// Largest depth grid accepted from a file (pixels).
pub const MAX_DEPTH_PIXELS: u64 = crate::limits::MAX_IMAGE_PIXELS;

/// Depth per cell in metres, image-aligned; 0 or non-finite means none.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthGrid {
    /// Width in cells.
    pub width: u32,
    /// Height in cells.
    pub height: u32,
    /// Depth along each cell's ray, metres.
    pub depth_m: Vec<f32>,
}

/// A panorama's depth.
#[derive(Debug, Clone, PartialEq)]
pub enum DepthMap {
    /// Depth per cell (a depth image).
    Grid(DepthGrid),
    /// Planes per cell (Street View): exact along any ray in the cell.
    Planes(PlaneDepthMap),
}

/// What is wrong with a 16-bit image (a depth or truth image).
#[derive(Debug, thiserror::Error)]
pub enum DepthImageError {
    /// Not a PNG, or a damaged one.
    #[error("not a readable PNG: {0}")]
    Png(String),
    /// Not one 16-bit channel.
    #[error("the image is {0}, not 16-bit grayscale")]
    Format(String),
    /// Too large.
    #[error("the image is {0} x {1}, more than limits::MAX_IMAGE_PIXELS")]
    TooLarge(u32, u32),
}

impl DepthMap {
    /// Width and height in cells.
    pub fn size(&self) -> (u32, u32) {
        match self {
            DepthMap::Grid(g) => (g.width, g.height),
            DepthMap::Planes(p) => (p.width, p.height),
        }
    }

    /// Depth in metres along the unit ENU ray `dir_enu` through image
    /// position `(u_frac, v_frac)` (fractions of the width and height) of a
    /// panorama whose Street View frame is `plane_frame`; `None` where there
    /// is no depth. Grids give the depth of the nearest cell; plane maps
    /// intersect the ray with the cell's plane.
    #[inline]
    pub fn depth_at(
        &self,
        u_frac: f64,
        v_frac: f64,
        dir_enu: DVec3,
        plane_frame: &PlaneFrame,
    ) -> Option<f64> {
        let (w, h) = self.size();
        let x = ((u_frac * w as f64) as u32).min(w - 1);
        let y = ((v_frac * h as f64) as u32).min(h - 1);
        match self {
            DepthMap::Grid(g) => {
                let d = g.depth_m[(y * w + x) as usize];
                (d.is_finite() && d > 0.0).then_some(d as f64)
            }
            DepthMap::Planes(p) => p.depth_along(x, y, plane_frame.from_enu(dir_enu)),
        }
    }
}

/// Decodes a 16-bit grayscale PNG into `(width, height, samples)`.
pub fn gray16_from_png(bytes: &[u8]) -> Result<(u32, u32, Vec<u16>), DepthImageError> {
    let mut decoder = png::Decoder::new_with_limits(
        std::io::Cursor::new(bytes),
        png::Limits {
            bytes: crate::limits::MAX_IMAGE_ALLOC_BYTES as usize,
        },
    );
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder
        .read_info()
        .map_err(|e| DepthImageError::Png(e.to_string()))?;
    let info = reader.info();
    let (w, h) = (info.width, info.height);
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Sixteen {
        return Err(DepthImageError::Format(format!(
            "{:?} at {} bits",
            info.color_type, info.bit_depth as u8
        )));
    }
    if w as u64 * h as u64 > MAX_DEPTH_PIXELS {
        return Err(DepthImageError::TooLarge(w, h));
    }
    let mut buf = vec![0u8; reader.output_buffer_size().unwrap_or(0)];
    let frame = reader
        .next_frame(&mut buf)
        .map_err(|e| DepthImageError::Png(e.to_string()))?;
    let buf = &buf[..frame.buffer_size()];
    let n = w as usize * h as usize;
    if buf.len() < 2 * n {
        return Err(DepthImageError::Png("short image data".into()));
    }
    let samples = buf
        .chunks_exact(2)
        .take(n)
        .map(|c| u16::from_be_bytes([c[0], c[1]]))
        .collect();
    Ok((w, h, samples))
}

/// Decodes a 16-bit grayscale PNG in millimetres.
pub fn depth_from_png(bytes: &[u8]) -> Result<DepthGrid, DepthImageError> {
    let (width, height, samples) = gray16_from_png(bytes)?;
    Ok(DepthGrid {
        width,
        height,
        depth_m: samples.into_iter().map(|s| s as f32 / 1000.0).collect(),
    })
}

/// Encodes a depth grid as a 16-bit grayscale PNG in millimetres (depths
/// beyond 65.535 m saturate there; none is 0), with optional text chunks.
pub fn depth_to_png(grid: &DepthGrid, text: &[(&str, &str)]) -> Vec<u8> {
    let samples: Vec<u16> = grid
        .depth_m
        .iter()
        .map(|&d| {
            if d.is_finite() && d > 0.0 {
                (d as f64 * 1000.0).round().clamp(1.0, 65535.0) as u16
            } else {
                0
            }
        })
        .collect();
    gray16_png(grid.width, grid.height, &samples, text)
}

/// Encodes 16-bit grayscale samples as a PNG with text chunks.
pub fn gray16_png(width: u32, height: u32, samples: &[u16], text: &[(&str, &str)]) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Sixteen);
        enc.set_compression(png::Compression::Fast);
        for (k, v) in text {
            let _ = enc.add_itxt_chunk(k.to_string(), v.to_string());
        }
        let bytes: Vec<u8> = samples.iter().flat_map(|s| s.to_be_bytes()).collect();
        if let Ok(mut w) = enc.write_header() {
            let _ = w.write_image_data(&bytes);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_in_millimetres() {
        let grid = DepthGrid {
            width: 4,
            height: 2,
            depth_m: vec![0.0, 1.0, 2.5, 65.0, f32::INFINITY, 0.001, 12.3456, 100.0],
        };
        let png = depth_to_png(&grid, &[("units", "mm")]);
        let back = depth_from_png(&png).unwrap();
        assert_eq!((back.width, back.height), (4, 2));
        let want = [0.0, 1.0, 2.5, 65.0, 0.0, 0.001, 12.346, 65.535];
        for (g, w) in back.depth_m.iter().zip(want) {
            assert!((g - w).abs() < 1e-6, "{g} vs {w}");
        }
    }

    #[test]
    fn wrong_bit_depth_and_garbage_are_errors() {
        let img = image::GrayImage::new(8, 4);
        let mut png8 = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut png8),
            image::ImageFormat::Png,
        )
        .unwrap();
        let e = depth_from_png(&png8).unwrap_err().to_string();
        assert!(e.contains("not 16-bit grayscale"), "{e}");
        let e = depth_from_png(b"\x89PNG garbage").unwrap_err().to_string();
        assert!(e.contains("not a readable PNG"), "{e}");
        let good = depth_to_png(
            &DepthGrid {
                width: 64,
                height: 32,
                depth_m: vec![3.0; 64 * 32],
            },
            &[],
        );
        assert!(depth_from_png(&good[..good.len() / 2]).is_err());
    }
}
