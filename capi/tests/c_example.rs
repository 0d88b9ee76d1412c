//! `examples/c/stream.c`, built with the system's C compiler against
//! `include/wayglass.h` and the library, draws the frames `wayglass
//! stream` draws, byte for byte: mono and stereo, with blank frames for
//! the lines both refuse.
//!
//! Needs `wayglass` built beside the library: `cargo test --workspace`
//! (the README's test command) builds both before running any test.

mod common;

use std::io::Write;
use std::process::{Command, Stdio};

/// Runs `cmd` with `input` on stdin; its stdout, and its stderr for
/// messages.
fn run(mut cmd: Command, input: &str) -> (Vec<u8>, String) {
    let mut child = cmd
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let input = input.to_owned();
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{cmd:?}: {}\n{err}", out.status);
    (out.stdout, err)
}

#[test]
fn the_c_example_draws_streams_frames() {
    let build = common::build_dir();
    // The library as this test run built it: cargo leaves a test build's
    // cdylib in deps/ (a `cargo build` copies it up beside `wayglass`).
    let lib_dir = build.join("deps");
    let lib = lib_dir.join("libwayglass_capi.so");
    let wayglass = build.join("wayglass");
    for f in [&lib, &wayglass] {
        assert!(
            f.exists(),
            "{} not built: run `cargo test --workspace`",
            f.display()
        );
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let tmp = tempfile::tempdir().unwrap();
    let exe = tmp.path().join("stream");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let built = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-I"])
        .arg(root.join("include"))
        .arg(root.join("examples/c/stream.c"))
        .arg("-L")
        .arg(&lib_dir)
        .args(["-lwayglass_capi", "-o"])
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| panic!("{cc}: {e}"));
    assert!(
        built.status.success(),
        "{cc}: {}",
        String::from_utf8_lossy(&built.stderr)
    );
    let lines = common::pose_lines();
    let n_lines = lines.lines().filter(|l| !l.trim().is_empty()).count();
    for (extra, args, eyes) in [
        ("", vec![], 1),
        (r#", "stereo": true"#, vec!["--stereo"], 2),
    ] {
        let mut c = Command::new(&exe);
        c.arg(common::config(extra))
            .env("LD_LIBRARY_PATH", &lib_dir);
        let (theirs, c_err) = run(c, &lines);
        let mut w = Command::new(&wayglass);
        w.args(["stream", "--from", common::FROM, "--to", "Ateneum"])
            .args(["--display", "vuzix-m100", "--adapter", "cpu"])
            .args(args);
        let (ours, _) = run(w, &lines);
        let frame = 428 * 240 * 4;
        assert_eq!(ours.len(), n_lines * eyes * frame, "stream's frames");
        assert_eq!(theirs.len(), ours.len(), "{c_err}");
        // The refused lines are blank in both, the rest drawn.
        let drawn = theirs
            .chunks_exact(frame)
            .filter(|f| f.iter().any(|&b| b != 0))
            .count();
        assert!(drawn >= (n_lines - 3) * eyes - 2, "{drawn} frames drawn");
        assert!(
            c_err.contains("stdin:5: ") && c_err.contains("sent a blank frame"),
            "{c_err}"
        );
        let first_off = theirs
            .iter()
            .zip(&ours)
            .position(|(a, b)| a != b)
            .map(|i| (i / frame, i % frame / 4));
        assert_eq!(
            first_off, None,
            "(frame, pixel) where the C example's frames first differ ({eyes} eyes)"
        );
    }
}
