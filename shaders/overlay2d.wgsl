// Screen-space triangles in pixels, textured: the alarm arrow, panels, the
// HUD's and legend's text (a coverage atlas), a background image; and the
// destination highlight's fill, where its depth pass marked the stencil.

// `Frame` and its binding (group 0): `frame.wgsl`, joined before this at
// load (`render::shader_module`).
@group(1) @binding(0) var tex: texture_2d<f32>;
@group(1) @binding(1) var samp: sampler;

// Keep in sync with Vertex2d in src/render/overlay2d.rs.
struct V2 {
    @location(0) pos_px: vec2<f32>,
    @location(1) uv: vec2<f32>,
    @location(2) colour: vec4<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) colour: vec4<f32>,
};

@vertex
fn vs_main(v: V2) -> VsOut {
    var out: VsOut;
    let ndc = vec2<f32>(v.pos_px.x / frame.viewport_px.x * 2.0 - 1.0, 1.0 - v.pos_px.y / frame.viewport_px.y * 2.0);
    out.clip = vec4<f32>(ndc, 0.0, 1.0);
    out.uv = v.uv;
    out.colour = v.colour;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let c = in.colour * textureSample(tex, samp, in.uv);
    // Premultiplied alpha.
    return vec4<f32>(c.rgb * c.a, c.a);
}

// The destination highlight's fill (drawn where the stencil marks it, once
// a sample): its colour, its alpha bounded by the frame's
// `highlight_alpha`.
@fragment
fn fs_fill(in: VsOut) -> @location(0) vec4<f32> {
    let a = in.colour.a * frame.highlight_alpha;
    return vec4<f32>(in.colour.rgb * a, a);
}
