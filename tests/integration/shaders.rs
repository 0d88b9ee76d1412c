//! Every shader in `shaders/` parses and validates with naga, as the
//! renderer loads it (`frame.wgsl` joined before each pipeline's), and the
//! `Frame` uniform's layout is the Rust struct's.

use wayglass::render::{shader_source, FrameUniform, FRAME_WGSL};

fn validate(name: &str, src: &str) -> naga::Module {
    let module = naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    module
}

#[test]
fn every_shader_parses_and_validates() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("wgsl") {
            continue;
        }
        let body = std::fs::read_to_string(&path).unwrap();
        let name = path.display().to_string();
        if path.file_name().is_some_and(|f| f == "frame.wgsl") {
            assert_eq!(body, FRAME_WGSL, "the renderer's copy of frame.wgsl");
            validate(&name, &body);
        } else {
            assert!(
                !body.contains("struct Frame "),
                "{name} declares Frame: it comes from frame.wgsl"
            );
            validate(&name, &shader_source(&body));
        }
        n += 1;
    }
    assert!(n >= 5, "{n} shaders");
}

#[test]
fn the_frame_uniform_is_laid_out_as_the_rust_struct() {
    let module = validate("frame.wgsl", FRAME_WGSL);
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (handle, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some("Frame"))
        .expect("a Frame struct");
    let naga::TypeInner::Struct { members, span } = &ty.inner else {
        panic!("Frame is not a struct");
    };
    assert_eq!(*span as usize, std::mem::size_of::<FrameUniform>());
    assert_eq!(
        layouter[handle].size as usize,
        std::mem::size_of::<FrameUniform>()
    );
    let rust = [
        (
            "clip_from_world",
            std::mem::offset_of!(FrameUniform, clip_from_world),
        ),
        (
            "viewport_px",
            std::mem::offset_of!(FrameUniform, viewport_px),
        ),
        ("focal_px", std::mem::offset_of!(FrameUniform, focal_px)),
        (
            "point_scale",
            std::mem::offset_of!(FrameUniform, point_scale),
        ),
        (
            "highlight_alpha",
            std::mem::offset_of!(FrameUniform, highlight_alpha),
        ),
        (
            "highlight_rgba",
            std::mem::offset_of!(FrameUniform, highlight_rgba),
        ),
        (
            "ground_plane",
            std::mem::offset_of!(FrameUniform, ground_plane),
        ),
    ];
    let wgsl: Vec<(String, usize)> = members
        .iter()
        .map(|m| (m.name.clone().unwrap_or_default(), m.offset as usize))
        .collect();
    let rust: Vec<(String, usize)> = rust.iter().map(|(n, o)| (n.to_string(), *o)).collect();
    assert_eq!(wgsl, rust);
}
