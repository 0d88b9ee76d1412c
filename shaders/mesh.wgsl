// Triangles in the world with a colour per vertex: extruded buildings
// (occluders, the virtual view's fallback, the destination highlight), the
// turn arrow lying on the ground, the intersection contour.

// `Frame` and its binding (group 0): `frame.wgsl`, joined before this at
// load (`render::shader_module`).

// Keep in sync with MeshVertex in src/render/mesh.rs.
struct MeshIn {
    @location(0) pos: vec3<f32>,
    @location(1) colour: vec4<f32>,
    // Where it stands on the frame's ground, and how much (`on_ground`).
    @location(2) ground: vec3<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
};

fn transform(v: MeshIn) -> VsOut {
    var out: VsOut;
    out.clip = frame.clip_from_world * vec4<f32>(on_ground(v.pos, v.ground), 1.0);
    out.colour = v.colour;
    return out;
}

@vertex
fn vs_main(v: MeshIn) -> VsOut {
    return transform(v);
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    // Premultiplied alpha.
    return vec4<f32>(in.colour.rgb * in.colour.a, in.colour.a);
}

// The destination highlight's fill, written straight (on a frame cleared
// transparent with nothing under it: what the fill quad would leave).
@fragment
fn fs_highlight(in: VsOut) -> @location(0) vec4<f32> {
    return frame.highlight_rgba;
}

// The same, pushed 0.5% farther in depth: fallback geometry (the virtual
// view's extruded buildings) that the cloud's own points win ties against.
@vertex
fn vs_behind(v: MeshIn) -> VsOut {
    var out = transform(v);
    out.clip = vec4<f32>(out.clip.xy, out.clip.z * 0.995, out.clip.w);
    return out;
}
