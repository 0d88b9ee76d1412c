// The per-frame uniform every pipeline takes at group 0, joined before each
// pipeline's shader when it is loaded (`render::shader_module`). Keep in
// sync with FrameUniform in src/render/mod.rs: a test checks the layout
// naga gives this struct against the Rust struct's size and offsets.
struct Frame {
    clip_from_world: mat4x4<f32>,
    viewport_px: vec2<f32>,
    focal_px: f32,
    point_scale: f32,
    // The destination highlight's fill alpha is multiplied by this (its
    // bound on how much of the street it may hide).
    highlight_alpha: f32,
    // The highlight's fill as it lands on a transparent pixel
    // (premultiplied; the fill quad's colour, its alpha times
    // `highlight_alpha`): what its surfaces write straight on a frame
    // cleared transparent with nothing under them.
    highlight_rgba: vec4<f32>,
    // The frame's ground, z = a x + b y + c as (a, b, c, 0): a vertex on
    // the ground (`on_ground`) is lifted by its weight times the ground's
    // height at its ground point.
    ground_plane: vec4<f32>,
};

// `v`'s position with its height on the frame's ground: `ground` is the
// vertex's ground point (x, y) and weight (0: an absolute height).
fn on_ground(pos: vec3<f32>, ground: vec3<f32>) -> vec3<f32> {
    let g = frame.ground_plane;
    let lift = ground.z * (g.x * ground.x + g.y * ground.y + g.z);
    return vec3<f32>(pos.xy, pos.z + lift);
}

@group(0) @binding(0) var<uniform> frame: Frame;
