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
    "route", "guidance", "draw", "overlay", "render", "session", "store", "scenes", "sim", "eval",
    "batch", "viewer",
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

/// The sibling files (`super::<name>` or `crate::<folder>::<name>`) a file
/// in `folder` names outside comments.
fn sibling_paths(text: &str, folder: &str) -> Vec<String> {
    let crate_prefix = format!("crate::{folder}::");
    let mut out = Vec::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or("");
        for prefix in ["super::", crate_prefix.as_str()] {
            let mut rest = code;
            while let Some(i) = rest.find(prefix) {
                let after = &rest[i + prefix.len()..];
                let name = leading_ident(after);
                if !name.is_empty() {
                    out.push(name);
                }
                rest = after;
            }
        }
    }
    out
}

/// A circle in `edges` (file -> files it uses), as the files around it.
fn find_circle(edges: &BTreeMap<String, Vec<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        edges: &BTreeMap<String, Vec<String>>,
        path: &mut Vec<String>,
        done: &mut std::collections::BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == node) {
            return Some(path[i..].to_vec());
        }
        if !done.insert(node.to_string()) {
            return None;
        }
        path.push(node.to_string());
        for next in edges.get(node).into_iter().flatten() {
            if let Some(c) = visit(next, edges, path, done) {
                return Some(c);
            }
        }
        path.pop();
        None
    }
    let mut done = std::collections::BTreeSet::new();
    for start in edges.keys() {
        if let Some(c) = visit(start, edges, &mut Vec::new(), &mut done) {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_two_files_in_a_folder_import_each_other() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut circles = Vec::new();
    let mut folders = 0;
    for e in std::fs::read_dir(&src).unwrap() {
        let dir = e.unwrap().path();
        if !dir.is_dir() {
            continue;
        }
        folders += 1;
        let folder = dir.file_name().unwrap().to_string_lossy().to_string();
        let mut names = Vec::new();
        for f in std::fs::read_dir(&dir).unwrap() {
            let p = f.unwrap().path();
            let stem = p.file_stem().unwrap().to_string_lossy().to_string();
            // mod.rs is the folder itself: its children may use what it holds.
            if stem != "mod" && (p.is_dir() || p.extension().is_some_and(|x| x == "rs")) {
                names.push((stem, p));
            }
        }
        let mut edges: BTreeMap<String, Vec<String>> = BTreeMap::new();
        for (name, path) in &names {
            let text = if path.is_dir() {
                std::fs::read_to_string(path.join("mod.rs")).unwrap_or_default()
            } else {
                std::fs::read_to_string(path).unwrap()
            };
            let used = sibling_paths(&text, &folder)
                .into_iter()
                .filter(|u| u != name && names.iter().any(|(n, _)| n == u))
                .collect();
            edges.insert(name.clone(), used);
        }
        if let Some(c) = find_circle(&edges) {
            circles.push(format!("src/{folder}: {}", c.join(" -> ")));
        }
    }
    assert!(folders >= 10, "only {folders} folders read");
    assert!(
        circles.is_empty(),
        "import circles:\n{}",
        circles.join("\n")
    );
}

#[test]
fn the_circle_finder_finds_one_and_only_one() {
    let edges = |pairs: &[(&str, &str)]| {
        let mut m: BTreeMap<String, Vec<String>> = BTreeMap::new();
        for (a, b) in pairs {
            m.entry(a.to_string()).or_default().push(b.to_string());
            m.entry(b.to_string()).or_default();
        }
        m
    };
    let c = find_circle(&edges(&[("a", "b"), ("b", "c"), ("c", "a")])).unwrap();
    assert_eq!(c.len(), 3);
    assert!(find_circle(&edges(&[("a", "b"), ("b", "c"), ("a", "c")])).is_none());
    assert_eq!(
        sibling_paths(
            "use super::streets::X;\n// super::eval\nlet y = crate::map::osm::f();",
            "map"
        ),
        ["streets", "osm"]
    );
}
