//! The renderer on the CPU adapter (validation on): hand-computed
//! projections, occlusion, the highlight's nearest surface, backgrounds,
//! text in any script, determinism.

use std::sync::Arc;

use glam::{DVec2, DVec3};
use wayglass::camera::{Camera, Eye, Intrinsics, Projection};
use wayglass::pose::Pose;

use crate::common::backends::{self, CpuBackend};
use wayglass::render::text::{Fonts, TextItem, Weight};
use wayglass::render::{
    AdapterPreference, FrameDraw, Mesh, MeshVertex, PointInstance, PointSet, Renderer,
    SilhouetteMesh, SilhouetteVertex,
};

/// The CPU adapter on `backend` drawing with 4x MSAA, as a GPU does: these
/// tests count samples' coverage at edges (the CPU adapter's own FXAA
/// path is `render::fxaa`'s unit tests and the snapshots').
fn renderer_on(backend: &CpuBackend) -> Option<Renderer> {
    let mut ctx = backend.context()?;
    ctx.samples = 4;
    let r = Renderer::with_context(ctx, Fonts::shipped());
    assert_eq!(r.take_errors(), None);
    Some(r)
}

/// [`renderer_on`] each of Mesa's CPU backends present: every test here
/// runs on GL (llvmpipe) and, where it is installed, Vulkan (lavapipe).
fn renderers() -> Vec<(CpuBackend, Renderer)> {
    let out: Vec<_> = backends::ALL
        .iter()
        .filter_map(|b| Some((*b, renderer_on(b)?)))
        .collect();
    assert!(
        out.iter().any(|(b, _)| *b == backends::GL),
        "no llvmpipe GL adapter"
    );
    out
}

fn camera() -> Camera {
    // 400 x 300, f = 300: looking north from 1.6 m.
    let k = Intrinsics {
        width: 400,
        height: 300,
        fx: 300.0,
        fy: 300.0,
        cx: 200.0,
        cy: 150.0,
    };
    Camera::new(
        &Pose::from_angles(0.0, DVec2::ZERO, 1.6, 0.0, 0.0, 0.0),
        k,
        Eye::Mono,
        0.063,
    )
}

/// A vertical square facing the camera, `d` m north, `s` m wide, centred
/// at eye height.
fn wall(d: f32, s: f32, colour: [u8; 4]) -> Mesh {
    let v = |x: f32, z: f32| MeshVertex::new([x, d, 1.6 + z], colour);
    Mesh::new(
        vec![v(-s, -s), v(s, -s), v(s, s), v(-s, s)],
        vec![0, 1, 2, 0, 2, 3],
    )
}

/// A line of white regular text, 20 px, at the frame's bottom left.
fn caption(text: &str) -> TextItem {
    TextItem {
        text: text.into(),
        origin_px: [20.0, 280.0],
        size_px: 20.0,
        colour: [1.0; 4],
        weight: Weight::Regular,
    }
}

fn px(img: &image::RgbaImage, x: u32, y: u32) -> [u8; 4] {
    img.get_pixel(x, y).0
}

#[test]
fn a_square_lands_where_eq_3_9_puts_it() {
    for (backend, mut r) in renderers() {
        eprintln!("on {}", backend.name);
        let cam = camera();
        let mut d = FrameDraw::new(cam);
        d.overlay_meshes.push(wall(10.0, 1.0, [255, 0, 0, 255]));
        let img = r.render(&d).unwrap();
        // Corners at +-1 m, 10 m away: +-30 px around the centre.
        let Projection::InFront { u, v, .. } = cam.project(DVec3::new(1.0, 10.0, 2.6)) else {
            panic!()
        };
        assert!((u - 230.0).abs() < 1e-9 && (v - 120.0).abs() < 1e-9);
        assert_eq!(px(&img, 200, 150), [255, 0, 0, 255]);
        assert_eq!(px(&img, 228, 122), [255, 0, 0, 255]);
        assert_eq!(
            px(&img, 233, 150)[3],
            0,
            "outside the square is transparent"
        );
        assert_eq!(px(&img, 200, 117)[3], 0);
        // An edge through the middle of a pixel column is antialiased
        // (multisampling): half of the samples, about half coverage.
        let mut d = FrameDraw::new(cam);
        d.overlay_meshes.push(wall(10.0, 1.05, [255, 0, 0, 255]));
        let img = r.render(&d).unwrap();
        let a = px(&img, 231, 150)[3];
        assert!((96..=160).contains(&a), "{a}");
    }
}

#[test]
fn occluders_hide_overlays_behind_them_not_in_front() {
    for (backend, mut r) in renderers() {
        eprintln!("on {}", backend.name);
        let mut d = FrameDraw::new(camera());
        // A wall 8 m away hides the left half; the overlay square is at 10 m.
        let occ = {
            let v = |x: f32, z: f32| MeshVertex::new([x, 8.0, 1.6 + z], [0; 4]);
            Mesh::new(
                vec![v(-5.0, -5.0), v(0.0, -5.0), v(0.0, 5.0), v(-5.0, 5.0)],
                vec![0, 1, 2, 0, 2, 3],
            )
        };
        d.occluder_meshes.push(occ);
        d.overlay_meshes.push(wall(10.0, 1.0, [0, 255, 0, 255]));
        // And one in front of the occluder, at 5 m, low.
        let v = |x: f32, z: f32| MeshVertex::new([x, 5.0, 1.6 + z], [0, 0, 255, 255]);
        d.overlay_meshes.push(Mesh::new(
            vec![v(-0.5, -0.9), v(0.0, -0.9), v(0.0, -0.6), v(-0.5, -0.6)],
            vec![0, 1, 2, 0, 2, 3],
        ));
        let img = r.render(&d).unwrap();
        assert_eq!(
            px(&img, 185, 150)[3],
            0,
            "behind the occluder: hidden, and the occluder draws no colour"
        );
        assert_eq!(px(&img, 215, 150), [0, 255, 0, 255]);
        assert_eq!(
            px(&img, 190, 195),
            [0, 0, 255, 255],
            "in front of the occluder: shown"
        );
    }
}

#[test]
fn the_highlight_fills_its_nearest_visible_surface_once() {
    for (backend, mut r) in renderers() {
        eprintln!("on {}", backend.name);
        let mut d = FrameDraw::new(camera());
        // Two faces of the "building" one behind the other, both in the
        // highlight: the blend must happen once, not twice.
        let mut m = wall(10.0, 1.0, [255, 0, 255, 128]);
        let back = wall(12.0, 1.0, [255, 0, 255, 128]);
        let n = m.vertices.len() as u32;
        let mut vs = (*m.vertices).clone();
        vs.extend(back.vertices.iter().copied());
        let mut is = (*m.indices).clone();
        is.extend(back.indices.iter().map(|i| i + n));
        m.vertices = Arc::new(vs);
        m.indices = Arc::new(is);
        d.highlight_meshes.push(m);
        // (The fill's colour is the frame's, not the mesh's.)
        d.highlight_colour = [1.0, 0.0, 1.0, 128.0 / 255.0];
        // A point cloud occluder covering the right part, at 9 m.
        let pts: Vec<PointInstance> = (0..40)
            .flat_map(|i| {
                (0..40).map(move |j| PointInstance {
                    pos: [0.2 + i as f32 * 0.05, 9.0, 0.6 + j as f32 * 0.05],
                    half_size_m: 0.05,
                    colour: [0; 4],
                    building: 0,
                })
            })
            .collect();
        d.occluder_points.push(PointSet::spatial(1, pts));
        let img = r.render(&d).unwrap();
        let c = px(&img, 190, 150);
        assert_eq!(c[3], 128, "{c:?}: one layer of 50% alpha");
        assert_eq!(&c[..3], &[255, 0, 255]);
        assert_eq!(px(&img, 220, 150)[3], 0, "hidden by the cloud in front");
    }
}

/// On a frame cleared transparent the highlight's surfaces write its fill
/// straight; under any other clear they mark the stencil and a quad fills
/// it. A clear that is all but transparent (alpha 1e-6: no 8-bit value in
/// it) takes the second way to the same picture: the highlight's surfaces
/// two deep, partly behind an occluding cloud, and its own splats, with
/// one sample a pixel (the CPU adapter's FXAA) and four.
#[test]
fn the_highlight_written_straight_is_the_stencil_fill() {
    for samples in [1, 4] {
        let mut ctx = wayglass::render::RenderContext::new(AdapterPreference::Cpu)
            .expect("a CPU adapter (Mesa llvmpipe)");
        ctx.samples = samples;
        let mut r = Renderer::with_context(ctx, Fonts::shipped());
        let mut d = FrameDraw::new(camera());
        d.highlight_meshes.push(wall(10.0, 1.0, [255, 0, 255, 128]));
        d.highlight_meshes.push(wall(12.0, 1.5, [255, 0, 255, 128]));
        d.highlight_colour = [0.9, 0.2, 0.7, 0.6];
        d.highlight_alpha = 0.8;
        let splats = |x0: f32, y: f32| -> Vec<PointInstance> {
            (0..20)
                .flat_map(|i| {
                    (0..20).map(move |j| PointInstance {
                        pos: [x0 + i as f32 * 0.05, y, 0.6 + j as f32 * 0.05],
                        half_size_m: 0.05,
                        colour: [0; 4],
                        building: 0,
                    })
                })
                .collect()
        };
        d.occluder_points
            .push(PointSet::spatial(1, splats(0.2, 9.0)));
        d.highlight_points
            .push(PointSet::spatial(2, splats(-1.4, 8.0)));
        let straight = r.render(&d).unwrap();
        d.clear = [0.0, 0.0, 0.0, 1e-6];
        let filled = r.render(&d).unwrap();
        assert_eq!(r.take_errors(), None);
        let lit = straight.pixels().filter(|p| p[3] > 0).count();
        // The far face's 75 x 75 pixels (f = 300), less the cloud's hole
        // (about 28 x 28), with the near splats beside it.
        assert!(lit > 4_500, "{samples} samples: {lit} pixels drawn");
        let differ = straight
            .pixels()
            .zip(filled.pixels())
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differ, 0, "{samples} samples: {differ} pixels differ");
    }
}

/// A splat is a screen-facing square of side 2 h f / d pixels (half-size
/// h metres at depth d): here h = 0.1 m at 10 m with f = 300 gives 6 px,
/// centred where the point projects (200, 150).
#[test]
fn a_splat_is_a_square_of_its_size() {
    for (backend, mut r) in renderers() {
        eprintln!("on {}", backend.name);
        let mut d = FrameDraw::new(camera());
        d.colour_points.push(PointSet::spatial(
            7,
            vec![PointInstance {
                pos: [0.0, 10.0, 1.6],
                half_size_m: 0.1,
                colour: [0, 255, 0, 255],
                building: 0,
            }],
        ));
        let img = r.render(&d).unwrap();
        let lit: Vec<(u32, u32)> = img
            .enumerate_pixels()
            .filter(|(_, _, p)| p[3] > 0)
            .map(|(x, y, _)| (x, y))
            .collect();
        // Pixel centres inside [197, 203) x [147, 153): 6 x 6, corners included.
        assert_eq!(lit.len(), 36, "{lit:?}");
        for &(x, y) in &lit {
            assert!(
                (197..203).contains(&x) && (147..153).contains(&y),
                "({x}, {y})"
            );
        }
        assert_eq!(px(&img, 197, 147), [0, 255, 0, 255], "a square's corner");
    }
}

/// A building's splats are clipped at its silhouette when their centre
/// lies inside it. Building 4 (id 5) is a face 10 m north from x = -1 to
/// 0 m: its silhouette ends at pixel column 200 (f = 300). Its splats (half
/// 0.1 m: 3 px) run to x = -0.02 m, so unclipped they would hide the
/// highlight behind (12 m) up to column 202.
#[test]
fn splats_are_clipped_at_their_buildings_silhouette() {
    for (backend, mut r) in renderers() {
        eprintln!("on {}", backend.name);
        let silhouette = {
            let v = |x: f32, z: f32| SilhouetteVertex {
                pos: [x, 10.0, 1.6 + z],
                building: 5,
                ground: [0.0; 3],
            };
            SilhouetteMesh {
                key: None,
                vertices: Arc::new(vec![v(-1.0, -1.0), v(0.0, -1.0), v(0.0, 1.0), v(-1.0, 1.0)]),
                indices: Arc::new(vec![0, 1, 2, 0, 2, 3]),
                closed: false,
            }
        };
        let splat = |x: f32, z: f32, building: u32| PointInstance {
            pos: [x, 10.0, 1.6 + z],
            half_size_m: 0.1,
            colour: [0; 4],
            building,
        };
        let points = vec![
            // The building's own row of splats, up to its edge (v = 150).
            splat(-0.62, 0.0, 5),
            splat(-0.42, 0.0, 5),
            splat(-0.22, 0.0, 5),
            splat(-0.02, 0.0, 5),
            // Its splat centred outside the silhouette (the building is bigger
            // than mapped there): kept whole, (215, 168).
            splat(0.5, -0.6, 5),
            // A splat of nothing aligned (a tree) at the edge: kept, v = 132.
            splat(-0.02, 0.6, 0),
        ];
        let frame = |with_silhouettes: bool| {
            let mut d = FrameDraw::new(camera());
            d.highlight_meshes.push(wall(12.0, 3.0, [255, 0, 255, 255]));
            d.highlight_colour = [1.0, 0.0, 1.0, 1.0];
            d.occluder_points
                .push(PointSet::spatial(11, points.clone()));
            if with_silhouettes {
                d.silhouettes.push(silhouette.clone());
            }
            d
        };
        let img = r.render(&frame(true)).unwrap();
        assert_eq!(px(&img, 198, 150)[3], 0, "its splats hide what is behind");
        for x in [200, 201] {
            assert_eq!(
                px(&img, x, 150),
                [255, 0, 255, 255],
                "column {x}: past the silhouette, its splats are clipped"
            );
        }
        assert_eq!(px(&img, 215, 168)[3], 0, "a splat centred outside: whole");
        assert_eq!(px(&img, 201, 132)[3], 0, "a splat of no building: whole");
        let img = r.render(&frame(false)).unwrap();
        for x in [200, 201] {
            assert_eq!(px(&img, x, 150)[3], 0, "without the silhouettes: overhang");
        }
    }
}

#[test]
fn backgrounds_and_text() {
    for (backend, mut r) in renderers() {
        eprintln!("on {}", backend.name);
        let mut d = FrameDraw::new(camera());
        d.clear = [0.0, 0.0, 0.0, 1.0];
        d.texts.push(TextItem {
            text: "Ateneum アテネウム美術館".into(),
            origin_px: [10.0, 60.0],
            size_px: 24.0,
            colour: [1.0, 1.0, 1.0, 1.0],
            weight: Weight::Bold,
        });
        let img = r.render(&d).unwrap();
        assert!(img.pixels().all(|p| p[3] == 255), "black is opaque");
        // The Japanese half of the line is drawn: bright pixels right of the
        // Latin word.
        let latin_w = r.fonts.measure("Ateneum ", 24.0, Weight::Bold) as u32;
        let bright = (10 + latin_w + 2..10 + latin_w + 150)
            .flat_map(|x| (36..64).map(move |y| (x, y)))
            .filter(|&(x, y)| px(&img, x, y)[0] > 200)
            .count();
        assert!(bright > 150, "{bright}");
        // An image background is drawn under everything.
        let mut d = FrameDraw::new(camera());
        d.background_image = Some(Arc::new(image::RgbaImage::from_pixel(
            8,
            8,
            image::Rgba([10, 200, 30, 255]),
        )));
        let img = r.render(&d).unwrap();
        assert_eq!(px(&img, 5, 5), [10, 200, 30, 255]);
    }
}

#[test]
fn rendering_is_deterministic() {
    for (backend, mut r) in renderers() {
        eprintln!("on {}", backend.name);
        let mut d = FrameDraw::new(camera());
        d.overlay_meshes.push(wall(10.0, 1.3, [255, 120, 0, 200]));
        d.texts.push(caption("Käännä vasemmalle"));
        let a = r.render(&d).unwrap();
        let b = r.render(&d).unwrap();
        let mut r2 = renderer_on(&backend).unwrap();
        let c = r2.render(&d).unwrap();
        assert!(
            a == b && b == c,
            "the same inputs on the same adapter give the same bytes"
        );
    }
}

/// Profiling wraps the passes: each is submitted alone and timed, in the
/// frame's order, and the frame is the same picture (with 4 samples the
/// groups' passes store and load the multisampled targets between them;
/// with one sample, the frame itself).
#[test]
fn a_profiled_frame_times_each_pass_and_draws_the_same_picture() {
    for (backend, samples) in backends::ALL.into_iter().flat_map(|b| [(b, 4), (b, 1)]) {
        let Some(mut ctx) = backend.context() else {
            continue;
        };
        ctx.samples = samples;
        let mut r = Renderer::with_context(ctx, Fonts::shipped());
        let mut d = FrameDraw::new(camera());
        d.clear = [0.1, 0.2, 0.3, 1.0];
        d.colour_meshes.push(wall(20.0, 6.0, [40, 90, 40, 255]));
        d.occluder_meshes.push(wall(8.0, 0.5, [0; 4]));
        d.highlight_meshes.push(wall(12.0, 2.0, [255, 0, 255, 255]));
        d.highlight_colour = [1.0, 0.0, 1.0, 0.5];
        d.overlay_meshes.push(wall(6.0, 0.3, [255, 120, 0, 200]));
        d.texts.push(caption("Ateneum"));
        let plain = r.render(&d).unwrap();
        assert!(
            r.last_timings().passes.is_empty(),
            "no passes timed unasked"
        );
        r.set_profiling(true);
        let profiled = r.render(&d).unwrap();
        let names: Vec<&str> = r.last_timings().passes.iter().map(|p| p.name).collect();
        assert_eq!(
            names,
            [
                "silhouettes",
                "background",
                "cloud",
                "occluders",
                "highlight",
                "overlays",
                "screen",
                "copy"
            ],
            "{} with {samples} samples",
            backend.name
        );
        assert!(r.last_timings().passes.iter().all(|p| p.ms >= 0.0));
        assert!(
            plain == profiled,
            "{} with {samples} samples: the same picture",
            backend.name
        );
        assert_eq!(r.take_errors(), None);
    }
}

#[test]
fn bad_sizes_are_errors() {
    for (backend, mut r) in renderers() {
        eprintln!("on {}", backend.name);
        let mut cam = camera();
        cam.intrinsics.width = 0;
        assert!(r.render(&FrameDraw::new(cam)).is_err());
    }
}

/// Issue 24: a cached buffer not drawn for `CACHE_KEEP_FRAMES` frames is
/// dropped (a stream walking past its panoramas keeps its memory flat);
/// one drawn on every frame stays.
#[test]
fn buffers_not_drawn_for_a_while_are_dropped() {
    use wayglass::render::CACHE_KEEP_FRAMES;
    for (backend, mut r) in renderers() {
        eprintln!("on {}", backend.name);
        let splats = |key: u64| {
            PointSet::spatial(
                key,
                vec![PointInstance {
                    pos: [0.0, 10.0, 1.6],
                    half_size_m: 0.1,
                    colour: [0, 255, 0, 255],
                    building: 0,
                }],
            )
        };
        let mut d = FrameDraw::new(camera());
        d.colour_points.push(splats(901));
        d.colour_points.push(splats(902));
        r.render(&d).unwrap();
        assert_eq!(r.cached_buffers(), 2);
        // Then only 902, for longer than the keep.
        let mut d = FrameDraw::new(camera());
        d.colour_points.push(splats(902));
        for _ in 0..CACHE_KEEP_FRAMES + CACHE_KEEP_FRAMES / 4 + 1 {
            r.render(&d).unwrap();
        }
        assert_eq!(r.cached_buffers(), 1, "901 dropped, 902 kept");
        // Drawn again, it is uploaded again.
        d.colour_points.push(splats(901));
        let img = r.render(&d).unwrap();
        assert_eq!(r.cached_buffers(), 2);
        assert_eq!(img.get_pixel(200, 150)[1], 255);
    }
}

/// A closed solid (a box extruded from a footprint, as the buildings are)
/// drawn one-sided: from outside, the same depth as two-sided (a wall
/// behind it stays hidden); from inside, one-sided shows what lies beyond
/// its walls and two-sided (what a frame asks for where the camera may be
/// inside a building) hides it, as its inner faces do.
#[test]
fn closed_solids_are_culled_one_sided_only_where_asked() {
    for (backend, mut r) in renderers() {
        eprintln!("on {}", backend.name);
        let square = |x0: f64, y0: f64, x1: f64, y1: f64| {
            geo::MultiPolygon::new(vec![geo::Polygon::new(
                geo::LineString::from(vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]),
                vec![],
            )])
        };
        let solid = |fp: &geo::MultiPolygon<f64>| {
            let (mut v, mut i) = (Vec::new(), Vec::new());
            wayglass::overlay::geometry::extrude(fp, 0.0, 10.0, [1.0; 4], false, &mut v, &mut i);
            let mut m = Mesh::new(v, i);
            m.closed = true;
            m
        };
        let frame = |occluder: Mesh, one_sided: bool| {
            let mut d = FrameDraw::new(camera());
            d.occluder_meshes.push(occluder);
            d.overlay_meshes.push(wall(20.0, 1.0, [0, 255, 0, 255]));
            d.one_sided = one_sided;
            d
        };
        // Outside: a box 8 to 12 m north, in front of the wall at 20 m.
        let outside = solid(&square(-3.0, 8.0, 3.0, 12.0));
        for one_sided in [true, false] {
            let img = r.render(&frame(outside.clone(), one_sided)).unwrap();
            assert_eq!(px(&img, 200, 150)[3], 0, "one-sided {one_sided}: hidden");
        }
        // Inside: the camera within a box 10 m round it.
        let around = solid(&square(-10.0, -10.0, 10.0, 10.0));
        let img = r.render(&frame(around.clone(), true)).unwrap();
        assert_eq!(px(&img, 200, 150), [0, 255, 0, 255], "seen out of it");
        let img = r.render(&frame(around, false)).unwrap();
        assert_eq!(px(&img, 200, 150)[3], 0, "its inner wall hides it");
    }
}

/// A display pipeline's own device: the renderer runs on a device and
/// queue the caller opened (`RenderContext::from_device`) and draws the
/// same frame as on one it opens itself; a device short of a limit the
/// pipelines need is refused, the limit named; a frame past the device's
/// textures is an error, not a GPU panic.
#[test]
fn a_callers_device_draws_the_same_frame_or_is_refused_with_what_it_lacks() {
    use wayglass::render::{required_limits, RenderContext, RenderError};
    // A device with `limits`, its texture sides raised to the adapter's
    // where `raise`.
    let open = |backends: wgpu::Backends, limits: wgpu::Limits, raise: bool| {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let adapters = pollster::block_on(instance.enumerate_adapters(backends));
        let adapter = adapters
            .into_iter()
            .find(|a| a.get_info().device_type == wgpu::DeviceType::Cpu)?;
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            required_limits: if raise {
                limits.using_resolution(adapter.limits())
            } else {
                limits
            },
            ..Default::default()
        }))
        .ok()?;
        Some((device, queue, info))
    };
    let mut d = FrameDraw::new(camera());
    d.overlay_meshes.push(wall(10.0, 1.3, [255, 120, 0, 200]));
    d.highlight_meshes.push(wall(12.0, 2.0, [255, 0, 255, 255]));
    d.highlight_colour = [1.0, 0.0, 1.0, 0.5];
    d.texts.push(caption("Ateneum"));
    let mut ran = Vec::new();
    for backend in backends::ALL {
        let Some(mut own) = backend.renderer() else {
            continue;
        };
        let Some((device, queue, info)) = open(backend.backends, required_limits(), true) else {
            continue;
        };
        ran.push(backend.name);
        // Its features are not the renderer's own device's (no float
        // depth asked for): 24-bit depth, the same picture.
        let ctx =
            RenderContext::from_device(device, queue, info, Some(own.context().samples)).unwrap();
        assert_eq!(ctx.depth_format, wgpu::TextureFormat::Depth24PlusStencil8);
        let mut theirs = Renderer::with_context(ctx, Fonts::shipped());
        let a = own.render(&d).unwrap();
        let b = theirs.render(&d).unwrap();
        assert!(
            a == b,
            "{}: the caller's device drew another picture",
            backend.name
        );
        assert_eq!(theirs.take_errors(), None);

        // Short of bind groups: refused, the limit named.
        let short = wgpu::Limits {
            max_bind_groups: 1,
            ..required_limits()
        };
        let (device, queue, info) = open(backend.backends, short, true).unwrap();
        match RenderContext::from_device(device, queue, info, None) {
            Err(RenderError::DeviceLacks { lacks, .. }) => {
                assert!(lacks.contains("max_bind_groups is 1"), "{lacks}")
            }
            Err(e) => panic!("{e}"),
            Ok(_) => panic!("a device with one bind group was taken"),
        }
        // Textures of 1024 a side at most: a 1280-wide frame is refused.
        let small = wgpu::Limits {
            max_texture_dimension_2d: 1024,
            ..required_limits()
        };
        let (device, queue, info) = open(backend.backends, small, false).unwrap();
        assert_eq!(device.limits().max_texture_dimension_2d, 1024);
        {
            let ctx = RenderContext::from_device(device, queue, info, None).unwrap();
            let mut r = Renderer::with_context(ctx, Fonts::shipped());
            let mut wide = FrameDraw::new(camera());
            wide.camera.intrinsics.width = 1280;
            assert!(matches!(
                r.render(&wide),
                Err(RenderError::TooLargeForDevice { width: 1280, .. })
            ));
        }
    }
    eprintln!("on {ran:?}");
    assert!(ran.contains(&"gl"), "{ran:?}");
}

#[test]
fn meshes_on_the_ground_stand_on_the_frames_ground() {
    // A wall 2 m wide, 2 m tall above the ground, 10 m north; the frame's
    // ground rises 0.1 m a metre northward (z = 0.1 y): at y = 10 it is
    // 1 m up, so the wall spans 1-3 m, rows 150 + 300 (1.6 - z) / 10:
    // 168 down to 108 (on flat ground, 0-2 m: rows 198 to 138).
    let on_ground = |top_on: [f32; 2]| {
        let foot = |x: f32| MeshVertex::on_ground([x, 10.0, 0.0], [0, 255, 0, 255], [x, 10.0]);
        let top = |x: f32| MeshVertex::on_ground([x, 10.0, 2.0], [0, 255, 0, 255], top_on);
        Mesh::new(
            vec![foot(-1.0), foot(1.0), top(1.0), top(-1.0)],
            vec![0, 1, 2, 0, 2, 3],
        )
    };
    // (the frame's ground, where the wall's top stands on it (none: the
    // absolute `wall`), the rows it should span, why)
    let cases = [
        ([0.0; 3], Some([0.0, 10.0]), (138, 198), "flat: as stored"),
        ([0.0, 0.1, 0.0], Some([0.0, 10.0]), (108, 168), "lifted 1 m"),
        // The top standing on the ground at y = 20 (a roof over a
        // centroid further north, 2 m up): 4 m, row 78; the foot at 168.
        (
            [0.0, 0.1, 0.0],
            Some([0.0, 20.0]),
            (78, 168),
            "a roof's lift",
        ),
        // The plane's height term lifts alike (0.5 m).
        (
            [0.0, 0.0, 0.5],
            Some([0.0, 10.0]),
            (123, 183),
            "lifted 0.5 m",
        ),
        // `wall` is absolute (1.6 +- 1 m): not lifted at all.
        ([0.0, 0.1, 0.5], None, (120, 180), "absolute"),
    ];
    for (backend, mut r) in renderers() {
        eprintln!("on {}", backend.name);
        for (plane, top_on, (top, bottom), why) in &cases {
            let mut d = FrameDraw::new(camera());
            d.ground_plane = *plane;
            d.overlay_meshes.push(match top_on {
                Some(on) => on_ground(*on),
                None => wall(10.0, 1.0, [0, 255, 0, 255]),
            });
            let img = r.render(&d).unwrap();
            // The wall's rows in the middle column (edges antialiased).
            let rows: Vec<u32> = (0..300)
                .filter(|&y| px(&img, 200, y) == [0, 255, 0, 255])
                .collect();
            let (first, last) = (rows[0], rows[rows.len() - 1]);
            assert!(
                first.abs_diff(*top) <= 1 && last.abs_diff(*bottom) <= 1,
                "{why}: rows {first}-{last}, not {top}-{bottom}"
            );
        }
        assert_eq!(r.take_errors(), None);
    }
}
