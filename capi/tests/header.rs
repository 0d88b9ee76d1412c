//! `include/wayglass.h` is what cbindgen makes of `capi/src/lib.rs` with
//! `capi/cbindgen.toml`: a test fails where the committed header is stale.
//! `WAYGLASS_BLESS=1` writes it anew.

use std::path::Path;

#[test]
fn the_header_is_cbindgens_of_the_source() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).unwrap();
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen reads capi/src/lib.rs");
    let mut made = Vec::new();
    bindings.write(&mut made);
    let path = dir.join("../include/wayglass.h");
    if std::env::var_os("WAYGLASS_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &made).unwrap();
    }
    let committed = std::fs::read(&path)
        .unwrap_or_else(|e| panic!("{}: {e}; write it with WAYGLASS_BLESS=1", path.display()));
    assert!(
        committed == made,
        "include/wayglass.h is stale: regenerate it with WAYGLASS_BLESS=1 cargo test -p wayglass-capi --test header"
    );
    let text = String::from_utf8(made).unwrap();
    for f in [
        "const char *wg_version(void)",
        "wg_session *wg_session_new(const char *config_json, char **error)",
        "int wg_session_size(const wg_session *s, uint32_t *width, uint32_t *height)",
        "int wg_session_frame(wg_session *s,",
        "void wg_session_free(wg_session *s)",
        "void wg_string_free(char *s)",
        "typedef struct wg_session wg_session;",
    ] {
        assert!(text.contains(f), "the header lacks {f:?}:\n{text}");
    }
}
