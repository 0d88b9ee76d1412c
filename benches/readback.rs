//! The read-back's CPU half on a CPU rasteriser (`render::fxaa::resolve`):
//! a 1280 x 720 premultiplied frame as llvmpipe leaves it, turned into
//! the straight-alpha frame with its overlays' edges smoothed. Two
//! see-through frames, drawn here by hand so that the bench measures the
//! conversion alone: at a turn (an arrow, the junction's contour and a
//! label, 350 k of the frame's 922 k pixels in the overlays' rectangles)
//! and at arrival (the destination's translucent highlight over most of
//! the frame, its outline, the contour, the arrival banner: 830 k pixels
//! in the rectangles). On the stream these are most of the frames'
//! `readback_ms` (issue 24).

use criterion::{criterion_group, criterion_main, Criterion};
use wayglass::render::fxaa::{resolve, PixelRect, ResolveOutside};

const W: usize = 1280;
const H: usize = 720;

/// The pixels `x0..x1` by `y0..y1`.
fn rect(x0: u32, y0: u32, x1: u32, y1: u32) -> PixelRect {
    PixelRect { x0, y0, x1, y1 }
}

/// A transparent frame with `fill` (premultiplied) where `inside`.
fn paint(frame: &mut [u8], rect: PixelRect, fill: [u8; 4], inside: impl Fn(f32, f32) -> bool) {
    for y in rect.y0 as usize..rect.y1 as usize {
        for x in rect.x0 as usize..rect.x1 as usize {
            if inside(x as f32 + 0.5, y as f32 + 0.5) {
                frame[(y * W + x) * 4..][..4].copy_from_slice(&fill);
            }
        }
    }
}

/// Glyph-like marks: a row of 9 x 14 px letters, each a few strokes.
fn label(frame: &mut [u8], x0: u32, y0: u32, letters: u32) {
    for i in 0..letters {
        let x = x0 + i * 11;
        let r = PixelRect {
            x0: x,
            y0,
            x1: x + 9,
            y1: y0 + 14,
        };
        let k = i as f32;
        paint(frame, r, [255; 4], |px, py| {
            let (u, v) = (px - x as f32, py - y0 as f32);
            u < 2.0 || v < 2.0 || (u - v * (0.3 + (k % 3.0) * 0.2)).abs() < 1.2
        });
    }
}

/// The junction's contour on the ground: an ellipse's ring, 2 px wide,
/// translucent (premultiplied white at 80%).
fn contour(frame: &mut [u8], rect: PixelRect) {
    let (cx, cy, rx, ry) = (640.0, 540.0, 560.0, 130.0);
    paint(frame, rect, [204; 4], |x, y| {
        let (u, v) = ((x - cx) / rx, (y - cy) / ry);
        let d = (u * u + v * v).sqrt();
        // The ring's half-width, 1 px, in the ellipse's own measure.
        let px = 1.0 / (rx * u.abs() + ry * v.abs()).max(1.0) * d.max(1e-3);
        (d - 1.0).abs() < px
    });
}

fn turn_frame() -> (Vec<u8>, Vec<PixelRect>) {
    let mut f = vec![0u8; W * H * 4];
    // The arrow on the ground, opaque cyan, in the depth rectangle.
    let depth = rect(60, 400, 1220, 680);
    contour(&mut f, depth);
    paint(&mut f, depth, [0, 200, 230, 255], |x, y| {
        let (u, v) = ((x - 700.0) / 280.0, (y - 420.0) / 140.0);
        let bar = v > 0.3 && v < 0.7 && (0.0..0.6).contains(&u);
        let head = (0.6..1.0).contains(&u) && (v - 0.5).abs() < 0.5 * (1.0 - u) / 0.4;
        bar || head
    });
    // The instruction's plate and words, in the screen rectangle.
    let screen = rect(40, 40, 420, 110);
    paint(&mut f, screen, [0, 0, 0, 160], |_, _| true);
    label(&mut f, 56, 60, 30);
    (f, vec![depth, screen])
}

fn arrival_frame() -> (Vec<u8>, Vec<PixelRect>) {
    let mut f = vec![0u8; W * H * 4];
    let depth = rect(60, 0, 1280, 640);
    // The highlight, straight (255, 170, 0) at 35%, premultiplied, over
    // a facade seen at an angle; its outline opaque.
    let a = 0.35f32;
    let fill = [
        (255.0 * a).round() as u8,
        (170.0 * a).round() as u8,
        0,
        (255.0 * a).round() as u8,
    ];
    let facade = |x: f32, y: f32| x > 90.0 + y * 0.05 && y < 610.0 - x * 0.08;
    paint(&mut f, depth, fill, facade);
    paint(&mut f, depth, [255, 170, 0, 255], |x, y| {
        facade(x, y) && !(facade(x - 3.0, y) && facade(x, y + 3.0))
    });
    let screen = rect(200, 640, 1080, 700);
    contour(&mut f, depth);
    paint(&mut f, screen, [0, 0, 0, 160], |_, _| true);
    label(&mut f, 220, 660, 60);
    (f, vec![depth, screen])
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("readback");
    let mut out = vec![0u8; W * H * 4];
    for (name, (frame, rects)) in [
        ("resolve_1280x720_turn", turn_frame()),
        ("resolve_1280x720_arrival", arrival_frame()),
    ] {
        let px: u64 = rects.iter().map(|r| r.area()).sum();
        eprintln!("{name}: {px} pixels in the overlays' rectangles");
        for (how, outside) in [
            ("copied", ResolveOutside::Copy),
            ("one_colour", ResolveOutside::OneColour),
        ] {
            g.bench_function(format!("{name}_outside_{how}"), |b| {
                b.iter(|| resolve(&frame, W * 4, W as u32, H as u32, &rects, outside, &mut out))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
