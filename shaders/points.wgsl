// Point splats: each point of a cloud is a screen-facing square whose size
// in pixels follows its footprint in metres and its depth, so that facades
// read as surfaces: squares tile a panorama's sampling grid with the least
// overhang at silhouettes. Instanced: six vertices (two triangles) per point.

// Keep in sync with FrameUniform in src/render/mod.rs.
struct Frame {
    clip_from_world: mat4x4<f32>,
    viewport_px: vec2<f32>,
    focal_px: f32,
    point_scale: f32,
};

@group(0) @binding(0) var<uniform> frame: Frame;

// Keep in sync with PointInstance in src/render/points.rs.
struct PointIn {
    @location(0) pos: vec3<f32>,
    @location(1) half_size_m: f32,
    @location(2) colour: vec4<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) vi: u32, p: PointIn) -> VsOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    let c = corners[vi % 6u];
    var clip = frame.clip_from_world * vec4<f32>(p.pos, 1.0);
    // The clip w is the depth along the optical axis.
    let depth = max(clip.w, 0.05);
    let half_px = clamp(p.half_size_m * frame.focal_px / depth * frame.point_scale, 0.5, 96.0);
    let offset_ndc = c * half_px * 2.0 / frame.viewport_px;
    clip = vec4<f32>(clip.xy + offset_ndc * clip.w, clip.z, clip.w);
    var out: VsOut;
    out.clip = clip;
    out.colour = p.colour;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    // Premultiplied alpha.
    return vec4<f32>(in.colour.rgb * in.colour.a, in.colour.a);
}
