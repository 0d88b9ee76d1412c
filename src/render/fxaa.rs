//! Edge anti-aliasing on the CPU, for adapters that draw with one sample a
//! pixel ([`super::RenderContext::samples`]: a CPU rasteriser).
//!
//! Takes the frame as read back (premultiplied RGBA rows) and the pixels
//! where something other than the background was drawn; gives the frame
//! with smoothed edges in straight alpha. The method is FXAA's console
//! variant (Lottes 2009): the luma of the four 2 x 2 blocks around a
//! pixel gives the edge's direction, two and then four bilinear taps along
//! it blend across the edge, and the four-tap blend is kept only where its
//! luma stays within the neighbourhood's range. All four channels are
//! blended alike and the "luma" weighs in alpha, so that edges against
//! transparency (an overlay on a see-through frame) are smoothed too.
//!
//! Why here and not in a shader or with multisampling: on llvmpipe a 4x
//! target quadruples every clear, depth test and resolve (35-40 ms of a
//! 1280 x 720 frame on two cores), and even a full-frame pass that only
//! copies a texture costs 6-7 ms there, FXAA's taps 25 ms. On the CPU, the
//! pixels whose 3 x 3 neighbourhood is one colour (nearly all: the empty
//! see-through frame, flat fills) are copied, and only the rectangle where
//! overlays drew is looked at, in parallel rows, while the rasteriser's
//! threads are idle. Hand-written because no kept crate does FXAA on an
//! RGBA buffer.

use rayon::prelude::*;

/// A rectangle of pixels, `x0..x1` by `y0..y1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    /// Left, inclusive.
    pub x0: u32,
    /// Top, inclusive.
    pub y0: u32,
    /// Right, exclusive.
    pub x1: u32,
    /// Bottom, exclusive.
    pub y1: u32,
}

impl PixelRect {
    /// The whole of a `w` x `h` frame.
    pub fn full(w: u32, h: u32) -> Self {
        Self {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        }
    }

    /// Whether it holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.x0 >= self.x1 || self.y0 >= self.y1
    }

    /// The pixels in both, if any.
    pub fn intersect(&self, o: &PixelRect) -> Option<PixelRect> {
        let r = PixelRect {
            x0: self.x0.max(o.x0),
            y0: self.y0.max(o.y0),
            x1: self.x1.min(o.x1),
            y1: self.y1.min(o.y1),
        };
        (!r.is_empty()).then_some(r)
    }

    /// Its pixels.
    pub fn area(&self) -> u64 {
        if self.is_empty() {
            0
        } else {
            (self.x1 - self.x0) as u64 * (self.y1 - self.y0) as u64
        }
    }
}

/// Below this contrast (luma 0..1) a pixel is not an edge.
const EDGE_MIN: f32 = 1.0 / 24.0;
/// Relative contrast below which a pixel is not an edge.
const EDGE_REL: f32 = 1.0 / 8.0;
const REDUCE_MUL: f32 = 1.0 / 8.0;
const REDUCE_MIN: f32 = 1.0 / 128.0;
/// The farthest the blend reaches along an edge, pixels.
const SPAN_MAX: f32 = 8.0;

/// What the pixels outside the rectangles to smooth hold, for
/// [`resolve`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResolveOutside {
    /// Anything: each is converted.
    Copy,
    /// One colour, the frame's clear colour (a frame whose every draw was
    /// scissored to the rectangles): each run of them takes its first
    /// pixel's colour, read once, and the rest of it is not read.
    OneColour,
}

/// `src`: `h` rows of premultiplied RGBA, `stride` bytes apart, `w` pixels
/// each; `out`: `w * h * 4` bytes, written in straight alpha. Pixels in
/// the rectangles `aa` are anti-aliased, the rest copied (unpremultiplied;
/// with [`ResolveOutside::OneColour`], a run's first pixel for all of it).
pub fn resolve(
    src: &[u8],
    stride: usize,
    w: u32,
    h: u32,
    aa: &[PixelRect],
    outside: ResolveOutside,
    out: &mut [u8],
) {
    let (wu, hu) = (w as usize, h as usize);
    let row_bytes = wu * 4;
    if wu == 0 || hu == 0 {
        return;
    }
    let copy = |src: &[u8], dst: &mut [u8]| match outside {
        ResolveOutside::Copy => unpremultiply(src, dst),
        ResolveOutside::OneColour => {
            if src.len() >= 4 {
                let mut c = [0u8; 4];
                straight(&[src[0], src[1], src[2], src[3]], &mut c);
                fill(dst, c);
            }
        }
    };
    out[..row_bytes * hu]
        .par_chunks_mut(row_bytes)
        .enumerate()
        .for_each(|(y, dst)| {
            let row = &src[y * stride..][..row_bytes];
            // This row's spans to smooth, in order, merged.
            let mut spans: Vec<(usize, usize)> = aa
                .iter()
                .filter(|r| !r.is_empty() && (r.y0 as usize..r.y1 as usize).contains(&y))
                .map(|r| (r.x0 as usize, (r.x1 as usize).min(wu)))
                .collect();
            spans.sort_unstable();
            let mut done = 0;
            for (x0, x1) in spans {
                let x0 = x0.max(done);
                if x0 >= x1 {
                    continue;
                }
                copy(&row[done * 4..x0 * 4], &mut dst[done * 4..x0 * 4]);
                smooth_span(src, stride, wu, hu, y, x0..x1, dst);
                done = x1;
            }
            copy(&row[done * 4..], &mut dst[done * 4..]);
        });
}

/// Every pixel of `dst` set to `c`.
fn fill(dst: &mut [u8], c: [u8; 4]) {
    if c == [0; 4] {
        dst.fill(0);
    } else {
        for d in dst.chunks_exact_mut(4) {
            d.copy_from_slice(&c);
        }
    }
}

/// Pixels `xs` of row `y`, anti-aliased, into `dst` (the row).
fn smooth_span(
    src: &[u8],
    stride: usize,
    w: usize,
    h: usize,
    y: usize,
    xs: std::ops::Range<usize>,
    dst: &mut [u8],
) {
    let rows = [y.saturating_sub(1), y, (y + 1).min(h - 1)].map(|r| &src[r * stride..][..w * 4]);
    let word = |row: &[u8], x: usize| {
        let b = &row[x * 4..x * 4 + 4];
        u32::from_ne_bytes([b[0], b[1], b[2], b[3]])
    };
    // Blocks of 16 pixels whose 3-row band is one colour (most of them:
    // the see-through frame's emptiness, flat fills) are copied whole.
    const BLOCK: usize = 16;
    let mut x = xs.start;
    while x < xs.end {
        let end = (x + BLOCK).min(xs.end);
        let (l, r) = (x.saturating_sub(1), (end + 1).min(w));
        let first = &rows[1][x * 4..x * 4 + 4];
        // One colour along a row: the row equals itself moved by a pixel
        // (a memcmp).
        let uniform = rows.iter().all(|row| {
            let band = &row[l * 4..r * 4];
            &band[..4] == first && band[4..] == band[..band.len() - 4]
        });
        if uniform {
            let mut c = [0u8; 4];
            straight(&[first[0], first[1], first[2], first[3]], &mut c);
            fill(&mut dst[x * 4..end * 4], c);
            x = end;
            continue;
        }
        for x in x..end {
            let (l, r) = (x.saturating_sub(1), (x + 1).min(w - 1));
            let m = word(rows[1], x);
            // One colour all round: as it is.
            let flat = rows
                .iter()
                .all(|row| word(row, l) == m && word(row, x) == m && word(row, r) == m);
            let p = if flat {
                m.to_ne_bytes()
            } else {
                pixel(src, stride, w, h, x, y)
            };
            straight(&p, &mut dst[x * 4..x * 4 + 4]);
        }
        x = end;
    }
}

/// Premultiplied RGBA to straight alpha (transparent pixels are zeroed).
pub fn unpremultiply(src: &[u8], dst: &mut [u8]) {
    // Runs of transparent pixels (most of a see-through frame) at once.
    for (d, s) in dst.chunks_mut(64).zip(src.chunks(64)) {
        // (An OR over the chunk, which vectorises, where `all` would stop
        // early byte by byte.)
        if s.iter().fold(0u8, |a, &b| a | b) == 0 {
            d.fill(0);
            continue;
        }
        // One colour (a plate's fill): converted once.
        if s.len() > 4 && s[4..] == s[..s.len() - 4] {
            let mut c = [0u8; 4];
            straight(&[s[0], s[1], s[2], s[3]], &mut c);
            for d in d.chunks_exact_mut(4) {
                d.copy_from_slice(&c);
            }
            continue;
        }
        for (d, s) in d.chunks_exact_mut(4).zip(s.chunks_exact(4)) {
            straight(&[s[0], s[1], s[2], s[3]], d);
        }
    }
}

fn straight(s: &[u8; 4], d: &mut [u8]) {
    let a = s[3];
    if a == 0 {
        d.copy_from_slice(&[0, 0, 0, 0]);
    } else if a == 255 {
        d.copy_from_slice(s);
    } else {
        let t = &unpremultiplied()[a as usize * 256..][..256];
        d.copy_from_slice(&[t[s[0] as usize], t[s[1] as usize], t[s[2] as usize], a]);
    }
}

/// `c * 255 / a`, rounded, for every alpha `a` and channel `c` (at
/// `a * 256 + c`): a division per channel costs more than the rest of a
/// pixel.
fn unpremultiplied() -> &'static [u8] {
    static TABLE: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = vec![0u8; 256 * 256];
        for a in 1..256u32 {
            for c in 0..256u32 {
                t[(a * 256 + c) as usize] = ((c * 255 + a / 2) / a).min(255) as u8;
            }
        }
        t
    })
}

#[inline(always)]
fn at(src: &[u8], stride: usize, w: usize, h: usize, x: isize, y: isize) -> [u8; 4] {
    let x = x.clamp(0, w as isize - 1) as usize;
    let y = y.clamp(0, h as isize - 1) as usize;
    let i = y * stride + x * 4;
    [src[i], src[i + 1], src[i + 2], src[i + 3]]
}

#[inline(always)]
fn luma(c: [f32; 4]) -> f32 {
    (0.5 * (0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]) + 0.5 * c[3]) / 255.0
}

// (Built element by element: a profile of this loop found `[T; N]::map`
// left out of line.)
#[inline(always)]
fn to_f(c: [u8; 4]) -> [f32; 4] {
    [c[0] as f32, c[1] as f32, c[2] as f32, c[3] as f32]
}

#[inline(always)]
fn mix(a: [f32; 4], b: [f32; 4], ka: f32, kb: f32) -> [f32; 4] {
    [
        a[0] * ka + b[0] * kb,
        a[1] * ka + b[1] * kb,
        a[2] * ka + b[2] * kb,
        a[3] * ka + b[3] * kb,
    ]
}

/// Bilinear sample at `(u, v)` in pixels (pixel `(x, y)`'s centre is at
/// `x + 0.5, y + 0.5`), clamped at the frame's edges.
#[inline(always)]
fn bilinear(src: &[u8], stride: usize, w: usize, h: usize, u: f32, v: f32) -> [f32; 4] {
    let (sx, sy) = (u - 0.5, v - 0.5);
    let (fx, fy) = (floor(sx), floor(sy));
    let (tx, ty) = (sx - fx, sy - fy);
    let (x, y) = (fx as isize, fy as isize);
    let p = |dx, dy| to_f(at(src, stride, w, h, x + dx, y + dy));
    let top = mix(p(0, 0), p(1, 0), 1.0 - tx, tx);
    let bottom = mix(p(0, 1), p(1, 1), 1.0 - tx, tx);
    mix(top, bottom, 1.0 - ty, ty)
}

/// `v.floor()` for `|v| < 2^23` (a frame's coordinates): without SSE4.1,
/// `f32::floor` is a call into libm (with `round`'s, a tenth of the
/// smoothing in `benches/readback.rs`).
fn floor(v: f32) -> f32 {
    let t = v as i32 as f32;
    if t > v {
        t - 1.0
    } else {
        t
    }
}

/// `v.round()` (half away from zero) for `0 <= v < 2^23`, exactly, and
/// without libm's call: `v - trunc(v)` is exact there.
fn round(v: f32) -> f32 {
    let t = v as i32 as f32;
    if v - t >= 0.5 {
        t + 1.0
    } else {
        t
    }
}

/// The anti-aliased premultiplied pixel `(x, y)`.
fn pixel(src: &[u8], stride: usize, w: usize, h: usize, x: usize, y: usize) -> [u8; 4] {
    let (xi, yi) = (x as isize, y as isize);
    let mut n = [[0u8; 4]; 9];
    for (k, c) in n.iter_mut().enumerate() {
        *c = at(
            src,
            stride,
            w,
            h,
            xi + k as isize % 3 - 1,
            yi + k as isize / 3 - 1,
        );
    }
    let m = n[4];
    let mut f = [[0f32; 4]; 9];
    for (f, n) in f.iter_mut().zip(&n) {
        *f = to_f(*n);
    }
    // The 2 x 2 blocks' averages (FXAA's bilinear corner taps).
    let block = |a: usize, b: usize, c: usize, d: usize| {
        let (p, q, r, t) = (f[a], f[b], f[c], f[d]);
        let avg = |i: usize| 0.25 * (p[i] + q[i] + r[i] + t[i]);
        [avg(0), avg(1), avg(2), avg(3)]
    };
    let l_nw = luma(block(0, 1, 3, 4));
    let l_ne = luma(block(1, 2, 4, 5));
    let l_sw = luma(block(3, 4, 6, 7));
    let l_se = luma(block(4, 5, 7, 8));
    let l_m = luma(f[4]);
    let l_min = l_m.min(l_nw.min(l_ne).min(l_sw.min(l_se)));
    let l_max = l_m.max(l_nw.max(l_ne).max(l_sw.max(l_se)));
    if l_max - l_min < EDGE_MIN.max(l_max * EDGE_REL) {
        return m;
    }
    let dir = [
        -((l_nw + l_ne) - (l_sw + l_se)),
        (l_nw + l_sw) - (l_ne + l_se),
    ];
    let reduce = ((l_nw + l_ne + l_sw + l_se) * 0.25 * REDUCE_MUL).max(REDUCE_MIN);
    let rcp_min = 1.0 / (dir[0].abs().min(dir[1].abs()) + reduce);
    let span = |d: f32| (d * rcp_min).clamp(-SPAN_MAX, SPAN_MAX);
    let dir = [span(dir[0]), span(dir[1])];
    let (cu, cv) = (x as f32 + 0.5, y as f32 + 0.5);
    let tap = |k: f32| bilinear(src, stride, w, h, cu + dir[0] * k, cv + dir[1] * k);
    let a = mix(tap(1.0 / 3.0 - 0.5), tap(2.0 / 3.0 - 0.5), 0.5, 0.5);
    let b = mix(a, mix(tap(-0.5), tap(0.5), 0.25, 0.25), 0.5, 1.0);
    let l_b = luma(b);
    let c = if l_b < l_min || l_b > l_max { a } else { b };
    // Premultiplied: no channel above alpha.
    let alpha = round(c[3]).clamp(0.0, 255.0);
    let channel = |v: f32| round(v).clamp(0.0, alpha) as u8;
    [channel(c[0]), channel(c[1]), channel(c[2]), alpha as u8]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `w` x `h` premultiplied frame: opaque white where `inside`.
    fn frame(w: usize, h: usize, inside: impl Fn(f32, f32) -> bool) -> Vec<u8> {
        let mut v = vec![0u8; w * h * 4];
        for y in 0..h {
            for x in 0..w {
                if inside(x as f32 + 0.5, y as f32 + 0.5) {
                    v[(y * w + x) * 4..][..4].copy_from_slice(&[255; 4]);
                }
            }
        }
        v
    }

    /// `src` (`w` x `h`, rows unpadded) resolved with `aa` and `outside`.
    fn resolved(
        src: &[u8],
        w: usize,
        h: usize,
        aa: &[PixelRect],
        outside: ResolveOutside,
    ) -> Vec<u8> {
        let mut out = vec![0u8; w * h * 4];
        resolve(src, w * 4, w as u32, h as u32, aa, outside, &mut out);
        out
    }

    #[test]
    fn a_slanted_edge_gets_partial_alpha_and_flat_areas_stay() {
        let (w, h) = (64usize, 64usize);
        // A half-plane, edge at 1 in 3 (the stair-steps FXAA is for).
        let src = frame(w, h, |x, y| y > 20.0 + x / 3.0);
        let plain = resolved(&src, w, h, &[], ResolveOutside::Copy);
        assert_eq!(plain, src, "no AA: a straight copy");
        let r = PixelRect::full(w as u32, h as u32);
        let out = resolved(&src, w, h, &[r], ResolveOutside::Copy);
        let partial = out.chunks(4).filter(|p| p[3] > 10 && p[3] < 245).count();
        // About one pixel in two along the 64-pixel edge is blended.
        assert!(partial >= 20, "{partial} blended pixels");
        // Far from the edge: untouched, exactly.
        for (x, y) in [(5, 2), (60, 5), (5, 60), (40, 62)] {
            let i = (y * w + x) * 4;
            assert_eq!(out[i..i + 4], src[i..i + 4], "({x}, {y})");
        }
        // Straight alpha out: a blended white pixel is white.
        for p in out.chunks(4).filter(|p| p[3] > 0) {
            assert!(p[0] >= 250 && p[1] >= 250 && p[2] >= 250, "{p:?}");
        }
    }

    #[test]
    fn only_the_rectangle_is_smoothed() {
        let (w, h) = (32usize, 32usize);
        let src = frame(w, h, |x, y| y > 4.0 + x / 2.0);
        // Two overlapping rectangles making the right half.
        let r = PixelRect {
            x0: 16,
            y0: 0,
            x1: 28,
            y1: 32,
        };
        let r2 = PixelRect {
            x0: 20,
            y0: 0,
            x1: 32,
            y1: 32,
        };
        let out = resolved(&src, w, h, &[r2, r], ResolveOutside::Copy);
        for y in 0..h {
            for x in 0..16 {
                let i = (y * w + x) * 4;
                assert_eq!(out[i..i + 4], src[i..i + 4]);
            }
        }
        assert!(out
            .chunks(4)
            .enumerate()
            .any(|(i, p)| i % w >= 16 && p[3] > 0 && p[3] < 255));
    }

    #[test]
    fn outside_the_rectangles_one_colour_reads_a_pixel_a_run() {
        let (w, h) = (48usize, 24usize);
        // The clear colour, premultiplied black at half alpha, with a
        // white triangle inside the rectangle only.
        let mut src = frame(w, h, |x, y| x > 10.0 && x < 30.0 && y > 4.0 + x / 3.0);
        for p in src.chunks_mut(4).filter(|p| p[3] == 0) {
            p.copy_from_slice(&[0, 0, 0, 128]);
        }
        let r = PixelRect {
            x0: 8,
            y0: 0,
            x1: 32,
            y1: 24,
        };
        let copied = resolved(&src, w, h, &[r], ResolveOutside::Copy);
        let one = resolved(&src, w, h, &[r], ResolveOutside::OneColour);
        assert_eq!(copied, one, "a frame that is its clear colour outside");
        // A run outside is its first pixel's colour, whatever follows it
        // (which a frame scissored to the rectangle cannot hold).
        src[(2 * w + 40) * 4..][..4].copy_from_slice(&[255; 4]);
        let one = resolved(&src, w, h, &[r], ResolveOutside::OneColour);
        assert_eq!(one[(2 * w + 40) * 4..][..4], [0, 0, 0, 128]);
        let copied = resolved(&src, w, h, &[r], ResolveOutside::Copy);
        assert_eq!(copied[(2 * w + 40) * 4..][..4], [255; 4]);
    }

    #[test]
    fn padded_rows_and_straight_alpha() {
        // Two pixels a row, rows padded to 16 bytes; half-transparent red
        // premultiplied (128, 0, 0, 128) is straight (255, 0, 0, 128).
        let mut src = vec![0u8; 32];
        src[0..4].copy_from_slice(&[128, 0, 0, 128]);
        src[20..24].copy_from_slice(&[10, 20, 30, 255]);
        let mut out = vec![0u8; 16];
        resolve(&src, 16, 2, 2, &[], ResolveOutside::Copy, &mut out);
        assert_eq!(out[0..4], [255, 0, 0, 128]);
        assert_eq!(out[4..8], [0, 0, 0, 0]);
        assert_eq!(out[12..16], [10, 20, 30, 255]);
    }
}
