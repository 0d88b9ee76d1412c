//! Snapshot comparison, egui_kittest and vello style.
//!
//! A pixel fails when a channel differs by more than [`CHANNEL_TOLERANCE`]
//! (pixels transparent in both are skipped); an image fails when more than
//! `max(10, 0.04%)` of its pixels fail. On failure `snapshots/<name>.new.png`
//! and `snapshots/<name>.diff.png` (expected | failing pixels | actual) are
//! written and the counts at a few thresholds printed. `UPDATE_SNAPSHOTS=1`
//! rewrites the references. A missing reference fails.
//!
//! The references are llvmpipe GL's images; an image from another backend
//! ([`check_on`], `tests/common/backends.rs`) is compared with them under
//! that backend's allowance, its failure files named after it
//! (`<name>.vulkan.new.png`), and never rewrites them.

#![allow(dead_code)]

use std::path::PathBuf;

/// Largest per-channel difference of a passing pixel (out of 255).
pub const CHANNEL_TOLERANCE: u8 = 2;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("snapshots")
}

/// Pixels whose largest channel difference exceeds `threshold`, pixels
/// transparent in both skipped.
pub fn failing(a: &image::RgbaImage, b: &image::RgbaImage, threshold: u8) -> usize {
    a.pixels()
        .zip(b.pixels())
        .filter(|(p, q)| !(p[3] == 0 && q[3] == 0))
        .filter(|(p, q)| {
            p.0.iter()
                .zip(q.0.iter())
                .any(|(x, y)| x.abs_diff(*y) > threshold)
        })
        .count()
}

/// The most failing pixels an image of `n` pixels may have (on GL, the
/// references' backend).
pub fn allowed(n: usize) -> usize {
    allowed_on(n, &super::backends::GL)
}

/// The most failing pixels an image of `n` pixels from `backend` may have.
pub fn allowed_on(n: usize, backend: &super::backends::CpuBackend) -> usize {
    10.max(n * backend.allowed_per_10k / 10_000)
}

fn diff_image(expected: &image::RgbaImage, actual: &image::RgbaImage) -> image::RgbaImage {
    let (w, h) = actual.dimensions();
    let mut out = image::RgbaImage::from_pixel(3 * w, h, image::Rgba([40, 40, 40, 255]));
    for y in 0..h {
        for x in 0..w {
            let a = *actual.get_pixel(x, y);
            out.put_pixel(2 * w + x, y, a);
            if x < expected.width() && y < expected.height() {
                let e = *expected.get_pixel(x, y);
                out.put_pixel(x, y, e);
                let bad = !(e[3] == 0 && a[3] == 0)
                    && e.0
                        .iter()
                        .zip(a.0.iter())
                        .any(|(p, q)| p.abs_diff(*q) > CHANNEL_TOLERANCE);
                out.put_pixel(
                    w + x,
                    y,
                    if bad {
                        image::Rgba([255, 0, 0, 255])
                    } else {
                        image::Rgba([0, 0, 0, 255])
                    },
                );
            }
        }
    }
    out
}

/// Compares `actual` (rendered on GL) with `snapshots/<name>.png`; panics
/// with the counts on failure.
pub fn check(name: &str, actual: &image::RgbaImage) {
    check_on(name, actual, &super::backends::GL)
}

/// Compares `actual`, rendered on `backend`, with `snapshots/<name>.png`
/// under that backend's allowance; panics with the counts on failure.
pub fn check_on(name: &str, actual: &image::RgbaImage, backend: &super::backends::CpuBackend) {
    let path = dir().join(format!("{name}.png"));
    let tag = if backend.references {
        String::new()
    } else {
        format!(".{}", backend.name)
    };
    let new = dir().join(format!("{name}{tag}.new.png"));
    let diff = dir().join(format!("{name}{tag}.diff.png"));
    let update = std::env::var("UPDATE_SNAPSHOTS").is_ok_and(|v| v == "1");
    if update && backend.references {
        std::fs::create_dir_all(dir()).unwrap();
        save_small(actual, &path);
        let _ = std::fs::remove_file(&new);
        let _ = std::fs::remove_file(&diff);
        return;
    }
    let Ok(expected) = image::open(&path).map(|i| i.to_rgba8()) else {
        save_small(actual, &new);
        panic!(
            "no reference snapshot {}: the frame is in {}; if it is right, run UPDATE_SNAPSHOTS=1 cargo test",
            path.display(),
            new.display()
        );
    };
    if expected.dimensions() != actual.dimensions() {
        save_small(actual, &new);
        panic!(
            "{name}: size {:?}, reference {:?}; see {}",
            actual.dimensions(),
            expected.dimensions(),
            new.display()
        );
    }
    let n = failing(&expected, actual, CHANNEL_TOLERANCE);
    let limit = allowed_on((actual.width() * actual.height()) as usize, backend);
    if std::env::var("SNAPSHOT_REPORT").is_ok_and(|v| v == "1") {
        // For measuring how backends differ.
        eprintln!(
            "{name} on {}: {n} failing pixels (limit {limit})",
            backend.name
        );
    }
    if n > limit {
        save_small(actual, &new);
        diff_image(&expected, actual).save(&diff).unwrap();
        let counts: Vec<String> = [1u8, 2, 4, 8, 16, 32, 64]
            .iter()
            .map(|&t| format!(">{t}: {}", failing(&expected, actual, t)))
            .collect();
        panic!(
            "{name} on {}: {n} pixels differ by more than {CHANNEL_TOLERANCE}/255 (at most {limit} may); failing pixels by threshold: {}; see {} and {}; to accept (GL), run UPDATE_SNAPSHOTS=1 cargo test",
            backend.name,
            counts.join(", "),
            new.display(),
            diff.display()
        );
    }
    if std::env::var("SNAPSHOT_KEEP_NEW").is_ok_and(|v| v == "1") {
        // For measuring how adapters differ: keep this run's frame.
        save_small(actual, &new);
    } else {
        let _ = std::fs::remove_file(&new);
    }
    let _ = std::fs::remove_file(&diff);
}

/// Saves a PNG with the best compression.
pub fn save_small(img: &image::RgbaImage, path: &std::path::Path) {
    let file = std::fs::File::create(path).unwrap();
    let enc = image::codecs::png::PngEncoder::new_with_quality(
        std::io::BufWriter::new(file),
        image::codecs::png::CompressionType::Best,
        image::codecs::png::FilterType::Adaptive,
    );
    image::ImageEncoder::write_image(
        enc,
        img.as_raw(),
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgba8,
    )
    .unwrap();
}
