// Building silhouettes: the extruded footprints (as the panoramas aligned
// them) rasterised into an id target, nearest first, each pixel holding the
// building seen there (its index + 1; 0 for none). The point splats read it
// (`points.wgsl`) to clip a building's splats at its silhouette: the depth
// map's cells are ~0.7 degrees wide, so a splat at a corner overhangs it by
// up to half a cell, where the map's aligned outline ends within
// centimetres.

// `Frame` and its binding (group 0): `frame.wgsl`, joined before this at
// load (`render::shader_module`).

// Keep in sync with SilhouetteVertex in src/render/silhouettes.rs.
struct SilhouetteIn {
    @location(0) pos: vec3<f32>,
    @location(1) building: u32,
    // Where it stands on the frame's ground (`on_ground`).
    @location(2) ground: vec3<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) building: u32,
};

@vertex
fn vs_main(v: SilhouetteIn) -> VsOut {
    var out: VsOut;
    out.clip = frame.clip_from_world * vec4<f32>(on_ground(v.pos, v.ground), 1.0);
    out.building = v.building;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) u32 {
    return in.building;
}
