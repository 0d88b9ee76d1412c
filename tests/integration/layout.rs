//! The pipeline's layout: no module imports one later in the data flow.
//!
//! `lib.rs` lists the modules in the order data flows through them; a
//! module may use the ones before it and never one after (the simulator
//! and eval come after the whole pipeline, the viewer last). Read from the
//! `crate::` paths of every source file outside comments.

use std::collections::BTreeMap;
use std::path::Path;

/// The modules in the order data flows (as `lib.rs` lists them).
const ORDER: &[&str] = &[
    "limits", "frame", "pose", "camera", "map", "panorama", "cloud", "segment", "register",
    "route", "guidance", "draw", "overlay", "render", "session", "sim", "eval", "viewer",
];

/// The identifier `s` starts with.
fn leading_ident(s: &str) -> String {
    s.chars()
        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
        .collect()
}

/// Every `crate::<module>` a file names outside comments.
fn crate_paths(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            let after = &rest[i + "crate::".len()..];
            let name = leading_ident(after);
            if !name.is_empty() {
                out.push(name);
            }
            rest = after;
        }
    }
    // `use crate::{a::X, b::Y}` lists modules inside braces.
    let mut rest = text;
    while let Some(i) = rest.find("use crate::{") {
        let after = &rest[i + "use crate::{".len()..];
        let end = after.find("};").unwrap_or(after.len());
        for part in after[..end].split(',') {
            let name = leading_ident(part.trim());
            if !name.is_empty() {
                out.push(name);
            }
        }
        rest = after;
    }
    out
}

fn files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_module_imports_a_later_one() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    // lib.rs declares exactly these, in this order.
    let declared: Vec<&str> = lib
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .map(|l| l.trim_end_matches(';'))
        .collect();
    assert_eq!(declared, ORDER, "lib.rs's modules and their order");
    let rank: BTreeMap<&str, usize> = ORDER.iter().enumerate().map(|(i, m)| (*m, i)).collect();
    let mut all = Vec::new();
    files(&src, &mut all);
    let mut wrong = Vec::new();
    let mut seen = 0;
    for path in all {
        let rel = path.strip_prefix(&src).unwrap();
        let top = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy()
            .trim_end_matches(".rs")
            .to_string();
        // The binary's command line and the crate root sit above it all.
        let Some(&own) = rank.get(top.as_str()) else {
            continue;
        };
        let text = std::fs::read_to_string(&path).unwrap();
        for used in crate_paths(&text) {
            seen += 1;
            match rank.get(used.as_str()) {
                Some(&r) if r > own => wrong.push(format!("{} uses crate::{used}", rel.display())),
                _ => {}
            }
        }
    }
    assert!(seen > 100, "only {seen} crate paths read");
    assert!(
        wrong.is_empty(),
        "imports against the flow:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_reader_finds_braced_and_inline_paths() {
    let text = "use crate::{map::Map, pose::Pose};\n// crate::eval in a comment\nlet x = crate::render::rgba8(c);\n";
    assert_eq!(crate_paths(text), ["render", "map", "pose"]);
}
