//! Presents the demo walk's frames in a window, one a refresh, drawn
//! straight into a texture on the window's own GPU device
//! (`Session::frame_into`, no read-back), with the time each took on
//! screen. The window is eframe's (winit and wgpu: the viewer's windowing
//! stack); the renderer runs on the device eframe opened
//! (`RenderContext::from_device`), and egui shows the texture.
//!
//! ```sh
//! cargo run --release --example present            # until closed
//! cargo run --release --example present -- 120      # 120 frames, then the times
//! ```
//!
//! The frames are see-through (the glasses' optics show the world), on
//! the window's dark background as an additive display shows them; the
//! walk is the person's walk at 60 poses a second along the demo route
//! (Helsinki's railway station to Ateneum), at the Moverio BT-300's 1280
//! x 720.

use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use eframe::egui_wgpu::wgpu;
use wayglass::frame::LatLon;
use wayglass::pose::Pose;
use wayglass::render::text::Fonts;
use wayglass::render::{OutputAlpha, OutputTarget, RenderContext, Renderer};
use wayglass::session::{setup, Session, SessionConfig};
use wayglass::sim::walk::{walk_poses_with, WalkOptions};

/// The window's app: the session, the texture it draws into and egui's
/// handle of it, the walk, the times.
struct Present {
    session: Session<'static>,
    texture: wgpu::Texture,
    texture_id: egui::TextureId,
    poses: Vec<Pose>,
    next: usize,
    /// Milliseconds each `frame_into` took on this thread.
    draw_ms: Vec<f64>,
    /// Stop after this many frames, if given.
    frames: Option<usize>,
}

fn main() -> Result<()> {
    let frames = match std::env::args().nth(1) {
        Some(n) => Some(
            n.parse::<usize>()
                .context("the argument is a count of frames")?,
        ),
        None => None,
    };
    // The session borrows the map and the route for the program's life.
    let (map, _) = setup::load_map(None)?;
    let map: &'static _ = Box::leak(Box::new(map));
    let from = LatLon::new(60.17100, 24.94210);
    let route = setup::load_route(map, None, Some(from), Some("Ateneum"))?;
    let route: &'static _ = Box::leak(Box::new(route));
    let walk = WalkOptions {
        rate_hz: 60.0,
        ..WalkOptions::default()
    };
    let poses = walk_poses_with(map, route, None, &walk)
        .into_iter()
        .map(|(p, _)| p)
        .collect();
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("wayglass present")
            .with_inner_size([1280.0, 760.0]),
        // At the display's rate: egui-wgpu presents with AutoVsync by default.
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "wayglass present",
        options,
        Box::new(move |cc| {
            let app = Present::new(cc, map, route, poses, frames)?;
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow!("the window failed: {e}"))
}

impl Present {
    fn new(
        cc: &eframe::CreationContext<'_>,
        map: &'static wayglass::map::Map,
        route: &'static wayglass::route::Route,
        poses: Vec<Pose>,
        frames: Option<usize>,
    ) -> Result<Self, Box<dyn std::error::Error + Send + Sync>> {
        let rs = cc
            .wgpu_render_state
            .as_ref()
            .ok_or("eframe gave no wgpu device")?;
        let ctx = RenderContext::from_device(
            rs.device.clone(),
            rs.queue.clone(),
            rs.adapter.get_info(),
            None,
        )?;
        eprintln!("present: drawing on {}", ctx.describe());
        let renderer = Renderer::with_context(ctx, Fonts::shipped());
        let config = SessionConfig::default();
        let k = config.display.intrinsics();
        let session = Session::with_renderer(map, route, &[], config, renderer);
        let texture = rs.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("wayglass frame"),
            size: wgpu::Extent3d {
                width: k.width,
                height: k.height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            // egui samples its textures as gamma-space bytes ("NOT
            // sRGB-aware", egui-wgpu's shader) and blends premultiplied
            // in gamma space: a plain Rgba8Unorm texture, premultiplied,
            // is its convention. (An Rgba8UnormSrgb one would be decoded
            // once more by the sampler and shown too dark.)
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        let texture_id = rs.renderer.write().register_native_texture(
            &rs.device,
            &view,
            wgpu::FilterMode::Linear,
        );
        Ok(Self {
            session,
            texture,
            texture_id,
            poses,
            next: 0,
            draw_ms: Vec::new(),
            frames,
        })
    }

    /// The median and 99th percentile of the draw times, milliseconds.
    fn percentiles(&self) -> (f64, f64) {
        let mut v = self.draw_ms.clone();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| {
            v.get(((v.len() as f64 - 1.0) * q).round() as usize)
                .copied()
        };
        (at(0.5).unwrap_or(0.0), at(0.99).unwrap_or(0.0))
    }
}

impl eframe::App for Present {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        if self.next == self.poses.len() {
            // Round again from the start.
            self.next = 0;
            self.session.reset();
        }
        let pose = self.poses[self.next];
        self.next += 1;
        let target = OutputTarget::new(&self.texture).with_alpha(OutputAlpha::Premultiplied);
        let started = Instant::now();
        let drawn = self.session.frame_into(&pose, &[target]);
        self.draw_ms.push(started.elapsed().as_secs_f64() * 1e3);
        let (p50, p99) = self.percentiles();
        let said = match &drawn {
            Ok(f) => f.instruction.clone().unwrap_or_default(),
            Err(e) => format!("not drawn: {e}"),
        };
        let size = ui.available_size();
        let scale = (size.x / 1280.0).min((size.y - 40.0) / 720.0).max(0.1);
        ui.label(format!(
            "frame {} of {}: {:.1} ms to draw (p50 {p50:.1}, p99 {p99:.1}); {said}",
            self.next,
            self.poses.len(),
            self.draw_ms.last().copied().unwrap_or(0.0),
        ));
        ui.image(egui::load::SizedTexture::new(
            self.texture_id,
            egui::vec2(1280.0 * scale, 720.0 * scale),
        ));
        if self.frames.is_some_and(|n| self.draw_ms.len() >= n) {
            println!(
                "{} frames: frame_into p50 {p50:.2} ms, p99 {p99:.2} ms",
                self.draw_ms.len()
            );
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
        ui.ctx().request_repaint();
    }
}
