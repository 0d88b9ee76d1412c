//! What the C ABI's tests share: pose lines along the demo route, and the
//! build's own folder (where cargo put the library and `wayglass`).

use std::path::PathBuf;

use wayglass::frame::LatLon;

/// The demo route's start, as the config's `from` takes it.
pub const FROM: &str = "60.1710,24.9421";

/// A config for the demo route at the Vuzix M100's 428 x 240 on the CPU
/// adapter, with `extra` keys (`, "stereo": true`).
pub fn config(extra: &str) -> String {
    format!(
        r#"{{"from": "{FROM}", "to": "Ateneum", "display": "vuzix-m100", "adapter": "cpu"{extra}}}"#
    )
}

/// Pose lines: every 4 m along the demo route looking along it, at 1 s a
/// line, with a line that is not JSON, a blank one and one whose time goes
/// backwards among them.
pub fn pose_lines() -> String {
    let (map, _) = wayglass::session::setup::load_map(None).unwrap();
    let from: LatLon = FROM.parse().unwrap();
    let route =
        wayglass::session::setup::load_route(&map, None, Some(from), Some("Ateneum")).unwrap();
    let mut out = String::new();
    let mut s = 0.0;
    let mut t = 0.0;
    while s < route.length_m() {
        let p = route.point_at(s);
        out.push_str(&format!(
            "{{\"t\": {t}, \"e\": {:.3}, \"n\": {:.3}, \"heading\": {:.2}}}\n",
            p.x,
            p.y,
            route.bearing_at(s)
        ));
        if t == 3.0 {
            out.push_str("not a pose\n\n{\"t\": 1, \"e\": 0, \"n\": 0, \"heading\": 0}\n");
        }
        s += 4.0;
        t += 1.0;
    }
    out
}

/// The folder cargo built into (`target/debug`): the test's executable is
/// in its `deps/`.
#[allow(dead_code)] // abi.rs does not use it
pub fn build_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().and_then(|d| d.parent()).unwrap().to_owned()
}
