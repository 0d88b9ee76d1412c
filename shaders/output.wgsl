// The finished frame into a caller's texture (render::output): one
// full-screen triangle reads the resolved frame (premultiplied, its colours
// sRGB-encoded values in an Rgba8Unorm texture) texel for texel and writes
// it in the caller's encoding. The target's channel order (RGBA or BGRA) is
// the attachment's format's business; its sRGB encoding is applied by the
// hardware to what the fragment returns, so an sRGB target is handed linear
// values.

@group(1) @binding(0) var frame_colour: texture_2d<f32>;

@vertex
fn vs_full(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    // (0, 0), (2, 0), (0, 2) in uv: a triangle over the whole viewport.
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

fn texel(pos: vec4<f32>) -> vec4<f32> {
    return textureLoad(frame_colour, vec2<i32>(floor(pos.xy)), 0);
}

fn unpremultiplied(p: vec4<f32>) -> vec4<f32> {
    if p.a <= 0.0 {
        return vec4<f32>(0.0);
    }
    return vec4<f32>(min(p.rgb / p.a, vec3<f32>(1.0)), p.a);
}

// The sRGB transfer function's inverse (IEC 61966-2-1).
fn to_linear(c: vec3<f32>) -> vec3<f32> {
    let low = c / 12.92;
    let high = pow((c + 0.055) / 1.055, vec3<f32>(2.4));
    return select(high, low, c <= vec3<f32>(0.04045));
}

// Premultiplied, in a linear target: the frame's bytes as they are.
@fragment
fn fs_premultiplied(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    return texel(pos);
}

// Straight alpha, in a linear target.
@fragment
fn fs_straight(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    return unpremultiplied(texel(pos));
}

// Premultiplied, in an sRGB target: the colour decoded, then multiplied by
// alpha (premultiplied in linear light, as an sRGB pipeline blends).
@fragment
fn fs_premultiplied_srgb(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let s = unpremultiplied(texel(pos));
    return vec4<f32>(to_linear(s.rgb) * s.a, s.a);
}

// Straight alpha, in an sRGB target: the colour decoded (the hardware
// encodes it back to the frame's bytes).
@fragment
fn fs_straight_srgb(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let s = unpremultiplied(texel(pos));
    return vec4<f32>(to_linear(s.rgb), s.a);
}
