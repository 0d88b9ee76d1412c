//! Legibility measures on rendered frames: the contrast of text on its
//! plate against the brightest background, how much of the frame the
//! destination highlight covers and at what alpha, and the stereo
//! disparity of each layer.
//!
//! Takes a frame's rendered RGBA image (straight alpha, as the renderer
//! reads it back) and its layer records, or a stereo pair's records and
//! the eyes' cameras; gives numbers. Nothing here draws: the pixels are
//! the renderer's, the yardsticks WCAG 2's relative luminance and contrast
//! ratio and the pinhole camera's disparity.

use glam::DVec3;
use serde::Serialize;

use crate::camera::Camera;
use crate::overlay::{LayerRecords, TextRecord};

/// WCAG 2's relative luminance of an sRGB colour (bytes).
pub fn relative_luminance(rgb: [u8; 3]) -> f64 {
    let lin = |c: u8| {
        let c = f64::from(c) / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    0.2126 * lin(rgb[0]) + 0.7152 * lin(rgb[1]) + 0.0722 * lin(rgb[2])
}

/// WCAG 2's contrast ratio of two relative luminances (1 to 21).
pub fn contrast_ratio(a: f64, b: f64) -> f64 {
    (a.max(b) + 0.05) / (a.min(b) + 0.05)
}

/// A pixel of a straight-alpha overlay composited over an opaque
/// background colour.
pub(super) fn over(p: &image::Rgba<u8>, bg: [u8; 3]) -> [u8; 3] {
    let a = f64::from(p[3]) / 255.0;
    [0, 1, 2].map(|c| (f64::from(p[c]) * a + f64::from(bg[c]) * (1.0 - a)).round() as u8)
}

/// The contrast of a line of text against its plate with the world behind
/// it pure white (the brightest background: for light text on a dark plate
/// any other background gives more): the text's brightest pixel inside its
/// box against the brightest pixel of the plate's ring round that box (the
/// ring a pixel in from the plate's edge, whose pixels the edge covers only
/// in part, and a pixel out from the text's box, where glyphs' smoothing
/// and overshoot reach). None without a plate or with no ring pixel in the
/// frame.
pub fn plate_contrast(img: &image::RgbaImage, t: &TextRecord) -> Option<f64> {
    let plate = t.plate_px?;
    let (w, h) = (img.width() as i64, img.height() as i64);
    let inside = |b: &[f32; 4], x: i64, y: i64| {
        let (xf, yf) = (x as f32 + 0.5, y as f32 + 0.5);
        xf >= b[0] && xf < b[2] && yf >= b[1] && yf < b[3]
    };
    let (x0, y0) = (
        (plate[0].floor() as i64).max(0),
        (plate[1].floor() as i64).max(0),
    );
    let (x1, y1) = (
        (plate[2].ceil() as i64).min(w),
        (plate[3].ceil() as i64).min(h),
    );
    let (mut text_l, mut plate_l): (Option<f64>, Option<f64>) = (None, None);
    for y in y0..y1 {
        for x in x0..x1 {
            if !inside(&plate, x, y) {
                continue;
            }
            let l = relative_luminance(over(img.get_pixel(x as u32, y as u32), [255; 3]));
            let [a, b, c, d] = t.bbox_px;
            let [p0, p1, p2, p3] = plate;
            let slot = if inside(&t.bbox_px, x, y) {
                &mut text_l
            } else if inside(&[p0 + 1.0, p1 + 1.0, p2 - 1.0, p3 - 1.0], x, y)
                && !inside(&[a - 1.0, b - 1.0, c + 1.0, d + 1.0], x, y)
            {
                &mut plate_l
            } else {
                continue;
            };
            *slot = Some(slot.map_or(l, |v: f64| v.max(l)));
        }
    }
    Some(contrast_ratio(text_l?, plate_l?))
}

/// The fraction of the frame a highlight-alone render covers (any alpha)
/// and its largest alpha (0..1).
pub fn highlight_cover_and_alpha(img: &image::RgbaImage) -> (f64, f64) {
    let n = (img.width() as u64 * img.height() as u64).max(1);
    let (mut covered, mut max_a) = (0u64, 0u8);
    for p in img.pixels() {
        if p[3] > 0 {
            covered += 1;
            max_a = max_a.max(p[3]);
        }
    }
    (covered as f64 / n as f64, f64::from(max_a) / 255.0)
}

/// The distances a stereo pair's layers are seen at, metres, from their
/// horizontal disparity (left x minus right x) between the eyes:
/// `fx * ipd / disparity`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StereoDepths {
    /// The arrow's tip as its disparity places it.
    pub arrow_m: Option<f64>,
    /// The arrow's tip's true depth from the head (along the view).
    pub arrow_true_m: Option<f64>,
    /// The HUD's.
    pub hud_m: Option<f64>,
    /// The alarm's.
    pub alarm_m: Option<f64>,
    /// The destination label's.
    pub label_m: Option<f64>,
}

/// The depths of one stereo pair's layers: `left` and `right` are the
/// eyes' records, `cam` the left eye's camera (its intrinsics and
/// orientation), `ipd_m` the eyes' distance.
pub fn stereo_depths(
    left: &LayerRecords,
    right: &LayerRecords,
    cam: &Camera,
    ipd_m: f64,
) -> StereoDepths {
    let fx = cam.intrinsics.fx;
    let depth = |disparity: f64| (disparity > 1e-6).then(|| fx * ipd_m / disparity);
    let text = |l: &Option<TextRecord>, r: &Option<TextRecord>| {
        depth(f64::from(
            l.as_ref()?.origin_px[0] - r.as_ref()?.origin_px[0],
        ))
    };
    let head = cam.centre_enu + cam.world_from_camera * DVec3::new(0.5 * ipd_m, 0.0, 0.0);
    let (arrow_m, arrow_true_m) = match (&left.arrow, &right.arrow) {
        (Some(l), Some(r)) => match (l.tip_px, r.tip_px) {
            (Some(a), Some(b)) => {
                let tip = DVec3::from_array(l.tip_enu);
                let z = (cam.world_from_camera.inverse() * (tip - head)).z;
                (depth(a[0] - b[0]), (z > 0.0).then_some(z))
            }
            _ => (None, None),
        },
        _ => (None, None),
    };
    StereoDepths {
        arrow_m,
        arrow_true_m,
        hud_m: text(&left.hud, &right.hud),
        alarm_m: match (&left.alarm, &right.alarm) {
            (Some(l), Some(r)) => depth(f64::from(l.centre_px[0] - r.centre_px[0])),
            _ => None,
        },
        label_m: text(&left.label, &right.label),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wcag_luminance_and_contrast() {
        // WCAG's own end points: white on black is 21:1, a colour on itself
        // 1:1; #767676 on white is the 4.5:1 grey (4.54).
        let white = relative_luminance([255; 3]);
        let black = relative_luminance([0; 3]);
        assert!((white - 1.0).abs() < 1e-12 && black == 0.0);
        assert!((contrast_ratio(white, black) - 21.0).abs() < 1e-9);
        let grey = relative_luminance([0x76; 3]);
        assert!((contrast_ratio(white, grey) - 4.54).abs() < 0.01);
    }

    #[test]
    fn a_plate_is_measured_over_white() {
        // A 40 x 20 plate of black at alpha 0.72 with white text in its
        // middle: over white the plate is 255 * 0.28 = 71 (luminance
        // 0.063), the text 255: (1.05) / (0.113) = 9.3.
        let mut img = image::RgbaImage::new(60, 30);
        for y in 5..25 {
            for x in 10..50 {
                let text = (20..40).contains(&x) && (12..18).contains(&y);
                img.put_pixel(
                    x,
                    y,
                    if text {
                        image::Rgba([255, 255, 255, 255])
                    } else {
                        image::Rgba([0, 0, 0, 184])
                    },
                );
            }
        }
        let t = TextRecord {
            text: "x".into(),
            origin_px: [20.0, 18.0],
            bbox_px: [20.0, 12.0, 40.0, 18.0],
            plate_px: Some([10.0, 5.0, 50.0, 25.0]),
        };
        let c = plate_contrast(&img, &t).unwrap();
        let want = contrast_ratio(1.0, relative_luminance([71; 3]));
        assert!((c - want).abs() < 0.05 && (9.0..9.6).contains(&c), "{c}");
        // Without a plate: nothing to measure.
        assert_eq!(
            plate_contrast(
                &img,
                &TextRecord {
                    plate_px: None,
                    ..t.clone()
                }
            ),
            None
        );
        // A transparent plate over white is white: 1:1.
        let clear = image::RgbaImage::from_pixel(60, 30, image::Rgba([255, 255, 255, 0]));
        assert!((plate_contrast(&clear, &t).unwrap() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn cover_and_alpha() {
        let mut img = image::RgbaImage::new(10, 10);
        for x in 0..5 {
            img.put_pixel(x, 0, image::Rgba([255, 0, 255, 100]));
        }
        let (c, a) = highlight_cover_and_alpha(&img);
        assert!((c - 0.05).abs() < 1e-12 && (a - 100.0 / 255.0).abs() < 1e-12);
    }
}
