// Point splats: each point of a cloud is a screen-facing square whose size
// in pixels follows its footprint in metres and its depth, so that facades
// read as surfaces: squares tile a panorama's sampling grid with the least
// overhang at silhouettes. Instanced: six vertices (two triangles) per point.
// A splat of a building whose centre lies inside that building's silhouette
// (`silhouettes.wgsl`) is clipped to it: the splats' overhang at a corner
// is the depth map's cell, the silhouette's the alignment's centimetres.

// `Frame` and its binding (group 0): `frame.wgsl`, joined before this at
// load (`render::shader_module`).
// The building seen at each pixel, index + 1 (0: none).
@group(1) @binding(0) var silhouette_ids: texture_2d<u32>;

// Keep in sync with PointInstance in src/render/points.rs.
struct PointIn {
    @location(0) pos: vec3<f32>,
    @location(1) half_size_m: f32,
    @location(2) colour: vec4<f32>,
    @location(3) building: u32,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
    // The building whose silhouette clips the splat (index + 1), 0: not
    // clipped (no building, or its centre is not inside its silhouette).
    @location(1) @interpolate(flat) building: u32,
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
    let ndc = clip.xy / max(clip.w, 1e-6);
    let px = vec2<f32>(0.5 * (ndc.x + 1.0), 0.5 * (1.0 - ndc.y)) * frame.viewport_px;
    let inside = clip.w > 0.0 && px.x >= 0.0 && px.y >= 0.0
        && px.x < frame.viewport_px.x && px.y < frame.viewport_px.y;
    clip = vec4<f32>(clip.xy + offset_ndc * clip.w, clip.z, clip.w);
    var out: VsOut;
    out.clip = clip;
    out.colour = p.colour;
    // Clipped only where its centre lies inside its building's silhouette
    // (a centre off the frame reads none): read once a splat, here.
    var building = 0u;
    if p.building != 0u && inside {
        let centre_px = vec2<i32>(clamp(px, vec2<f32>(0.0), frame.viewport_px - 1.0));
        if textureLoad(silhouette_ids, centre_px, 0).r == p.building {
            building = p.building;
        }
    }
    out.building = building;
    return out;
}

// Whether the splat's fragment lies outside the silhouette that clips it.
fn outside_its_silhouette(in: VsOut) -> bool {
    if in.building == 0u {
        return false;
    }
    return textureLoad(silhouette_ids, vec2<i32>(in.clip.xy), 0).r != in.building;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    if outside_its_silhouette(in) {
        discard;
    }
    // Premultiplied alpha.
    return vec4<f32>(in.colour.rgb * in.colour.a, in.colour.a);
}

// The destination highlight's fill, written straight (on a frame cleared
// transparent with nothing under it: what the fill quad would leave).
@fragment
fn fs_highlight(in: VsOut) -> @location(0) vec4<f32> {
    if outside_its_silhouette(in) {
        discard;
    }
    return frame.highlight_rgba;
}
