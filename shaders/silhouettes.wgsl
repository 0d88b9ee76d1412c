// Building silhouettes: the extruded footprints (as the panoramas aligned
// them) rasterised into an id target, nearest first, each pixel holding the
// building seen there (its index + 1; 0 for none). The point splats read it
// (`points.wgsl`) to clip a building's splats at its silhouette: the depth
// map's cells are ~0.7 degrees wide, so a splat at a corner overhangs it by
// up to half a cell, where the map's aligned outline ends within
// centimetres.

// Keep in sync with FrameUniform in src/render/mod.rs.
struct Frame {
    clip_from_world: mat4x4<f32>,
    viewport_px: vec2<f32>,
    focal_px: f32,
    point_scale: f32,
};

@group(0) @binding(0) var<uniform> frame: Frame;

// Keep in sync with SilhouetteVertex in src/render/silhouettes.rs.
struct SilhouetteIn {
    @location(0) pos: vec3<f32>,
    @location(1) building: u32,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) building: u32,
};

@vertex
fn vs_main(v: SilhouetteIn) -> VsOut {
    var out: VsOut;
    out.clip = frame.clip_from_world * vec4<f32>(v.pos, 1.0);
    out.building = v.building;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) u32 {
    return in.building;
}
