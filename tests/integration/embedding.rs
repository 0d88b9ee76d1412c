//! Inside a display pipeline: frames drawn straight into the caller's
//! texture (`Session::frame_into`, `Renderer::render_to_texture`), read
//! back here and compared with the read-back path's images, in every
//! colour format and alpha convention a pipeline presents; and the
//! errors for textures that cannot take a frame.

use wayglass::camera::DisplayProfile;
use wayglass::render::text::Fonts;
use wayglass::render::{
    OutputAlpha, OutputBlend, OutputTarget, RenderError, Renderer, OUTPUT_FORMATS,
};
use wayglass::session::{FrameError, Session, SessionConfig};

use crate::common::{along, backends, world};

/// A texture of the caller's: `w` x `h` in `format`, drawn into and read
/// back.
fn texture(
    device: &wgpu::Device,
    (w, h): (u32, u32),
    format: wgpu::TextureFormat,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some("caller's"),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT
            | wgpu::TextureUsages::COPY_SRC
            | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    })
}

/// The texture's bytes, in RGBA order whatever its format's.
fn read_back(device: &wgpu::Device, queue: &wgpu::Queue, t: &wgpu::Texture) -> Vec<u8> {
    let (w, h) = (t.width(), t.height());
    let row = (w * 4).div_ceil(256) * 256;
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: row as u64 * h as u64,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut e = device.create_command_encoder(&Default::default());
    e.copy_texture_to_buffer(
        t.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(h),
            },
        },
        t.size(),
    );
    queue.submit([e.finish()]);
    buffer
        .slice(..)
        .map_async(wgpu::MapMode::Read, |r| r.unwrap());
    device
        .poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: None,
        })
        .unwrap();
    let data = buffer.slice(..).get_mapped_range().unwrap();
    let bgra = matches!(
        t.format(),
        wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
    );
    let mut out = Vec::with_capacity((w * h * 4) as usize);
    for y in 0..h as usize {
        for p in data[y * row as usize..][..w as usize * 4].chunks_exact(4) {
            if bgra {
                out.extend_from_slice(&[p[2], p[1], p[0], p[3]]);
            } else {
                out.extend_from_slice(p);
            }
        }
    }
    out
}

fn to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn to_srgb(l: f64) -> f64 {
    if l <= 0.0031308 {
        l * 12.92
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    }
}

/// What a texture of `format` with `alpha` should hold for one pixel of
/// the read-back path's image (straight alpha, sRGB-encoded colours),
/// computed here from the formats' definitions.
fn expected(s: [u8; 4], srgb: bool, alpha: OutputAlpha) -> [f64; 4] {
    let a = s[3] as f64 / 255.0;
    let c = |k: usize| s[k] as f64 / 255.0;
    let rgb = |f: &dyn Fn(f64) -> f64| [f(c(0)), f(c(1)), f(c(2))];
    let v = match (alpha, srgb) {
        (OutputAlpha::Straight, _) => rgb(&|x| x),
        // Premultiplied in the encoding's own values.
        (OutputAlpha::Premultiplied, false) => rgb(&|x| x * a),
        // Premultiplied in linear light, stored encoded.
        (OutputAlpha::Premultiplied, true) => rgb(&|x| to_srgb(to_linear(x) * a)),
    };
    let v = if a == 0.0 { [0.0; 3] } else { v };
    [v[0] * 255.0, v[1] * 255.0, v[2] * 255.0, s[3] as f64]
}

/// The largest difference of a channel between `got` and `want`, and the
/// pixels that differ by more than `tol`.
fn compare(
    got: &[u8],
    want: &image::RgbaImage,
    srgb: bool,
    alpha: OutputAlpha,
    tol: f64,
) -> (f64, usize) {
    let mut worst: f64 = 0.0;
    let mut off = 0;
    for (g, w) in got.chunks_exact(4).zip(want.pixels()) {
        let e = expected(w.0, srgb, alpha);
        let d = (0..4)
            .map(|k| (g[k] as f64 - e[k]).abs())
            .fold(0.0, f64::max);
        worst = worst.max(d);
        off += usize::from(d > tol);
    }
    (worst, off)
}

/// The walk up to a pose: five poses 1 m apart ending at distance `s`
/// along the route, turned by `turn_deg`.
fn walk(s: f64, turn_deg: f64) -> Vec<wayglass::pose::Pose> {
    let r = &world().route;
    (0..5)
        .map(|i| along(r, s - 4.0 + i as f64, turn_deg, 0.0, i as f64 * 0.7))
        .collect()
}

/// Through `Session::frame_into`, on the demo route (Vuzix M100, 428 x
/// 240): the first right turn's arrow, the alarm looking away, Ateneum's
/// highlight; each into textures of the four formats, premultiplied and
/// straight, replaced and blended over. On each of Mesa's CPU backends,
/// with 4 samples (the read-back path's anti-aliasing is then the
/// GPU's, the same for both: with one sample it smooths on the CPU, which
/// a texture drawn on the GPU does not get).
#[test]
fn frames_into_the_callers_texture_hold_the_read_back_paths_pixels() {
    let w = world();
    let r = &w.route;
    let t1 = r.turns[0].distance_m;
    let spots = [
        (t1 - 10.0, 0.0),
        (t1 - 20.0, 90.0),
        (r.length_m() - 20.0, 0.0),
    ];
    let mut ran = Vec::new();
    for backend in backends::ALL {
        let Some(mut ctx) = backend.context() else {
            continue;
        };
        ctx.samples = 4;
        let (device, queue) = (ctx.device.clone(), ctx.queue.clone());
        let mut renderer = Renderer::with_context(ctx, Fonts::shipped());
        let config = SessionConfig {
            display: DisplayProfile::VuzixM100,
            ..SessionConfig::default()
        };
        let size = (428, 240);
        let mut session = Session::on_renderer(&w.map, r, &w.panos, config, &mut renderer);
        let mut worst_by = Vec::new();
        for (s, turn) in spots {
            let poses = walk(s, turn);
            session.reset();
            let mut want = None;
            for p in &poses {
                want = Some(session.frame(p).unwrap());
            }
            let want = want.unwrap();
            let img = &want.images[0].1;
            assert!(img.pixels().any(|p| p[3] > 0), "{s}: nothing drawn");
            for format in OUTPUT_FORMATS {
                for alpha in [OutputAlpha::Premultiplied, OutputAlpha::Straight] {
                    let tex = texture(&device, size, format);
                    let target = OutputTarget::new(&tex).with_alpha(alpha);
                    session.reset();
                    let mut got = None;
                    for p in &poses {
                        got = Some(session.frame_into(p, &[target]).unwrap());
                    }
                    let got = got.unwrap();
                    assert!(got.images.is_empty());
                    assert_eq!(got.layers_drawn, want.layers_drawn);
                    assert_eq!(got.instruction, want.instruction);
                    let bytes = read_back(&device, &queue, &tex);
                    // Straight and linear: the same bytes up to the
                    // rounding of one division; premultiplied from the
                    // straight image's rounded colours: one level; in
                    // sRGB the curve's slope near black adds one.
                    let srgb = format.is_srgb();
                    let tol = if srgb && alpha == OutputAlpha::Premultiplied {
                        2.0
                    } else {
                        1.0
                    };
                    let (worst, off) = compare(&bytes, img, srgb, alpha, tol);
                    worst_by.push((format, alpha, worst));
                    assert_eq!(
                        off, 0,
                        "{}: {s:.0} m, {format:?} {alpha:?}: {off} pixels off by more than {tol} (worst {worst})",
                        backend.name
                    );
                }
            }
            // Blended over an opaque grey frame: source over, by hand. The
            // walk's first poses go the read-back way (each frame blended
            // over would pile onto the last), the grey is written, and the
            // last pose is drawn over it.
            let tex = texture(&device, size, wgpu::TextureFormat::Rgba8Unorm);
            session.reset();
            let (last, first) = poses.split_last().unwrap();
            for p in first {
                session.frame(p).unwrap();
            }
            let grey = vec![[90u8, 90, 90, 255]; 428 * 240].concat();
            queue.write_texture(
                tex.as_image_copy(),
                &grey,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(428 * 4),
                    rows_per_image: Some(240),
                },
                tex.size(),
            );
            let target = OutputTarget::new(&tex).with_blend(OutputBlend::Over);
            session.frame_into(last, &[target]).unwrap();
            let bytes = read_back(&device, &queue, &tex);
            for (g, w) in bytes.chunks_exact(4).zip(img.pixels()) {
                let a = w[3] as f64 / 255.0;
                for k in 0..3 {
                    let want = w[k] as f64 * a + 90.0 * (1.0 - a);
                    assert!((g[k] as f64 - want).abs() <= 1.5, "over: {g:?} for {w:?}");
                }
                assert_eq!(g[3], 255);
            }
        }
        eprintln!("{}: worst channel differences {worst_by:?}", backend.name);
        ran.push(backend.name);
    }
    assert!(ran.contains(&"gl"), "{ran:?}");
}

/// Both eyes into two textures, the Moverio's 1280 x 720 each: each holds
/// its eye's read-back image.
#[test]
fn both_eyes_go_into_their_own_textures() {
    let w = world();
    let r = &w.route;
    let mut ctx = backends::GL.context().expect("llvmpipe");
    ctx.samples = 4;
    let (device, queue) = (ctx.device.clone(), ctx.queue.clone());
    let mut renderer = Renderer::with_context(ctx, Fonts::shipped());
    let config = SessionConfig {
        stereo_ipd_m: Some(0.063),
        ..SessionConfig::default()
    };
    let mut session = Session::on_renderer(&w.map, r, &w.panos, config, &mut renderer);
    let poses = walk(r.turns[0].distance_m - 10.0, 0.0);
    let mut want = None;
    for p in &poses {
        want = Some(session.frame(p).unwrap());
    }
    let want = want.unwrap();
    assert_eq!(want.images.len(), 2);
    let format = wgpu::TextureFormat::Bgra8UnormSrgb;
    let (left, right) = (
        texture(&device, (1280, 720), format),
        texture(&device, (1280, 720), format),
    );
    let targets = [
        OutputTarget::new(&left).with_alpha(OutputAlpha::Straight),
        OutputTarget::new(&right).with_alpha(OutputAlpha::Straight),
    ];
    session.reset();
    for p in &poses {
        session.frame_into(p, &targets).unwrap();
    }
    for (tex, (_, img)) in [&left, &right].into_iter().zip(&want.images) {
        let (worst, off) = compare(
            &read_back(&device, &queue, tex),
            img,
            true,
            OutputAlpha::Straight,
            1.0,
        );
        assert_eq!(off, 0, "worst {worst}");
    }
    assert_ne!(want.images[0].1, want.images[1].1, "the eyes differ");
}

/// A texture that cannot take the frame is refused, saying why, and so
/// is a count of textures other than the eyes'; nothing panics and the
/// session draws on afterwards.
#[test]
fn textures_that_cannot_take_the_frame_are_refused() {
    let w = world();
    let r = &w.route;
    let ctx = backends::GL.context().expect("llvmpipe");
    let device = ctx.device.clone();
    let mut renderer = Renderer::with_context(ctx, Fonts::shipped());
    let config = SessionConfig {
        display: DisplayProfile::VuzixM100,
        ..SessionConfig::default()
    };
    let mut session = Session::on_renderer(&w.map, r, &w.panos, config, &mut renderer);
    let pose = along(r, 30.0, 0.0, 0.0, 0.0);
    let good = texture(&device, (428, 240), wgpu::TextureFormat::Rgba8Unorm);
    let bad_target = |msg: &str, t: &wgpu::Texture, session: &mut Session| match session
        .frame_into(&pose, &[OutputTarget::new(t)])
    {
        Err(FrameError::Render(RenderError::BadTarget(why))) => {
            assert!(why.contains(msg), "{why}")
        }
        other => panic!("{msg}: {other:?}"),
    };
    bad_target(
        "it is 427 x 240 x 1; the frame is 428 x 240 x 1",
        &texture(&device, (427, 240), wgpu::TextureFormat::Rgba8Unorm),
        &mut session,
    );
    bad_target(
        "its format is Rgba16Float",
        &texture(&device, (428, 240), wgpu::TextureFormat::Rgba16Float),
        &mut session,
    );
    let sampled_only = device.create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: good.size(),
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Bgra8Unorm,
        usage: wgpu::TextureUsages::TEXTURE_BINDING,
        view_formats: &[],
    });
    bad_target("lacks RENDER_ATTACHMENT", &sampled_only, &mut session);
    for given in [0, 2] {
        let targets = vec![OutputTarget::new(&good); given];
        match session.frame_into(&pose, &targets) {
            Err(e @ FrameError::Targets { .. }) => {
                assert_eq!(
                    e.to_string(),
                    format!("{given} textures given to draw into, for 1 eyes")
                )
            }
            other => panic!("{given}: {other:?}"),
        }
    }
    session
        .frame_into(&pose, &[OutputTarget::new(&good)])
        .unwrap();
}

/// Watches nothing: a frame drawn with it goes the eye-by-eye way.
struct Unwatched;

impl wayglass::session::FrameObserver for Unwatched {
    fn rendered(
        &mut self,
        _: wayglass::camera::Eye,
        _: &wayglass::draw::FrameDraw,
        _: &mut wayglass::overlay::LayerRecords,
        _: &mut Renderer,
    ) -> Result<(), RenderError> {
        Ok(())
    }
}

/// A stereo pair drawn as two submissions before either is waited for
/// (`Renderer::render_pair`, what `Session::frame` does for two eyes) is,
/// byte for byte, the pair drawn one eye after the other (an observed
/// frame goes that way), at the Moverio's 1280 x 720 with the CPU's
/// anti-aliasing (one sample), along the first turn and at arrival; on
/// each of Mesa's CPU backends. And `frame_handed` hands the same images
/// on, left eye first.
#[test]
fn a_pair_submitted_together_is_the_pair_drawn_eye_by_eye() {
    let w = world();
    let r = &w.route;
    let mut ran = Vec::new();
    for backend in backends::ALL {
        let Some(ctx) = backend.context() else {
            continue;
        };
        let mut renderer = Renderer::with_context(ctx, Fonts::shipped());
        let config = SessionConfig {
            stereo_ipd_m: Some(0.063),
            ..SessionConfig::default()
        };
        let mut session = Session::on_renderer(&w.map, r, &w.panos, config, &mut renderer);
        let t1 = r.turns[0].distance_m;
        for (s, turn) in [
            (t1 - 10.0, 0.0),
            (t1 - 20.0, 90.0),
            (r.length_m() - 15.0, 0.0),
        ] {
            let poses = walk(s, turn);
            let mut runs = Vec::new();
            for way in 0..3 {
                session.reset();
                let mut last = Vec::new();
                for p in &poses {
                    last = match way {
                        0 => session.frame(p).unwrap().images,
                        1 => {
                            session
                                .frame_observed(p, None, &mut Unwatched)
                                .unwrap()
                                .images
                        }
                        _ => {
                            let mut handed = Vec::new();
                            let f = session
                                .frame_handed(p, None, &mut |eye, img| handed.push((eye, img)))
                                .unwrap();
                            assert!(f.images.is_empty());
                            handed
                        }
                    };
                }
                runs.push(last);
            }
            let eyes: Vec<_> = runs[0].iter().map(|(e, _)| *e).collect();
            assert_eq!(
                eyes,
                [wayglass::camera::Eye::Left, wayglass::camera::Eye::Right]
            );
            assert!(
                runs[0][0].1.pixels().any(|p| p[3] > 0),
                "{s}: nothing drawn"
            );
            for (way, run) in runs.iter().enumerate().skip(1) {
                assert!(
                    run == &runs[0],
                    "{}: {s:.0} m: way {way} differs from the pair submitted together",
                    backend.name
                );
            }
        }
        ran.push(backend.name);
    }
    assert!(ran.contains(&"gl"), "{ran:?}");
}
