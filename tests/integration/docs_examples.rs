//! The shell examples of the README and `docs/` run: every ```sh block is
//! taken line by line, in a fresh empty folder per block; a `wayglass ...`
//! or `cargo run --release -- ...` line is run with the binary under test,
//! copied away from the source tree (as `cargo install` puts it: the
//! sample map is embedded), and must succeed; any other line (`cargo
//! test`, `cargo install`, a script) names a cargo subcommand or a script
//! that is there, and is not run (it is this test suite, an install, or a
//! fuzzing session); `cargo run --release --example NAME` names an example
//! that is there (it opens a window). ```console blocks (the C example's
//! build, which `capi/tests/c_example.rs` runs) are not taken. The README's demo writes its contact sheet.

use std::path::{Path, PathBuf};
use std::process::Command;

fn docs() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut v = vec![root.join("README.md")];
    let mut d: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    d.sort();
    v.extend(d);
    v
}

/// The ```sh blocks of a Markdown text, each as its lines.
fn sh_blocks(text: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut cur: Option<Vec<String>> = None;
    for line in text.lines() {
        match (&mut cur, line.trim_end()) {
            (None, "```sh") => cur = Some(Vec::new()),
            (Some(_), "```") => out.push(cur.take().unwrap()),
            (Some(b), l) => b.push(l.to_owned()),
            (None, _) => {}
        }
    }
    out
}

/// Splits a command line into words: white space outside double quotes.
fn words(line: &str) -> Vec<String> {
    let mut v = Vec::new();
    let (mut w, mut quoted, mut any) = (String::new(), false, false);
    for c in line.chars() {
        match c {
            '"' => {
                quoted = !quoted;
                any = true;
            }
            c if c.is_whitespace() && !quoted => {
                if any {
                    v.push(std::mem::take(&mut w));
                    any = false;
                }
            }
            c => {
                w.push(c);
                any = true;
            }
        }
    }
    if any {
        v.push(w);
    }
    v
}

#[test]
fn every_shell_example_runs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let bin = tempfile::tempdir().unwrap();
    let exe = bin.path().join("wayglass");
    std::fs::copy(env!("CARGO_BIN_EXE_wayglass"), &exe).unwrap();
    let mut ran = 0;
    let mut demos = 0;
    for doc in docs() {
        let text = std::fs::read_to_string(&doc).unwrap();
        for block in sh_blocks(&text) {
            let dir = tempfile::tempdir().unwrap();
            for line in block {
                // A comment runs to the end of the line (no example quotes a #).
                let command = line.split('#').next().unwrap().trim();
                if command.is_empty() {
                    continue;
                }
                let w = words(command);
                let args: Vec<&str> = match w.iter().map(String::as_str).collect::<Vec<_>>()[..] {
                    ["wayglass", ref rest @ ..] => rest.to_vec(),
                    ["cargo", "run", "--release", "--", ref rest @ ..] => rest.to_vec(),
                    // An example opens a window: it is there, and not run.
                    ["cargo", "run", "--release", "--example", name, ..] => {
                        let file = root.join("examples").join(format!("{name}.rs"));
                        assert!(file.is_file(), "{}: {line}", doc.display());
                        continue;
                    }
                    ["cargo", sub, ..] => {
                        assert!(
                            ["test", "install", "build", "bench"].contains(&sub),
                            "{}: {line}",
                            doc.display()
                        );
                        continue;
                    }
                    [script, ..] => {
                        assert!(root.join(script).is_file(), "{}: {line}", doc.display());
                        continue;
                    }
                    [] => continue,
                };
                let out = Command::new(&exe)
                    .args(&args)
                    .current_dir(dir.path())
                    .env_remove("CARGO_MANIFEST_DIR")
                    .output()
                    .unwrap();
                assert!(
                    out.status.success(),
                    "{}: {line}\n{}",
                    doc.display(),
                    String::from_utf8_lossy(&out.stderr)
                );
                ran += 1;
                if args.first() == Some(&"demo") {
                    let sheet = image::open(dir.path().join("out/demo/contact_sheet.png")).unwrap();
                    assert!(sheet.width() > 1000, "{}", sheet.width());
                    assert!(dir
                        .path()
                        .join("out/demo/see-through/frames.jsonl")
                        .exists());
                    demos += 1;
                }
            }
        }
    }
    // The README's demo and its first route (three commands), at least.
    assert!(ran >= 4 && demos >= 1, "{ran} examples ran, {demos} demos");
}

#[test]
fn the_readme_is_short_and_its_links_resolve() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    assert!(
        readme.lines().count() <= 150,
        "{} lines",
        readme.lines().count()
    );
    for doc in docs() {
        let text = std::fs::read_to_string(&doc).unwrap();
        let base = doc.parent().unwrap();
        for (i, _) in text.match_indices("](") {
            let rest = &text[i + 2..];
            let target = &rest[..rest.find(')').unwrap()];
            if target.starts_with("http") {
                continue;
            }
            let (file, anchor) = target.split_once('#').unwrap_or((target, ""));
            let linked = if file.is_empty() {
                doc.clone()
            } else {
                base.join(file)
            };
            assert!(linked.exists(), "{}: {target}", doc.display());
            if !anchor.is_empty() {
                let t = std::fs::read_to_string(&linked).unwrap();
                let found = t.lines().any(|l| {
                    l.starts_with('#') && {
                        let h = l.trim_start_matches('#').trim().to_lowercase();
                        let a: String = h
                            .chars()
                            .filter(|c| c.is_alphanumeric() || *c == '-' || *c == ' ' || *c == '_')
                            .collect();
                        a.replace(' ', "-") == anchor
                    }
                });
                assert!(
                    found,
                    "{}: no heading for #{anchor} in {}",
                    doc.display(),
                    linked.display()
                );
            }
        }
    }
}

/// docs/commands.md gives each command a section (`## wayglass COMMAND`)
/// whose text names every option the command's `--help` lists, and the
/// index table links to each section.
#[test]
fn every_commands_options_are_in_its_section() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let doc = std::fs::read_to_string(root.join("docs/commands.md")).unwrap();
    let commands = [
        "demo",
        "render",
        "stream",
        "view",
        "route",
        "guide",
        "map info",
        "map export",
        "pano synth",
        "pano synth-route",
        "cloud",
        "segment",
        "eval",
        "prepare",
        "batch plan",
        "batch run",
        "batch reduce",
        "batch status",
    ];
    let mut missing = Vec::new();
    for c in commands {
        let heading = format!("\n## wayglass {c}\n");
        let Some(start) = doc.find(&heading) else {
            missing.push(format!("no section {heading:?}"));
            continue;
        };
        let rest = &doc[start + heading.len()..];
        let section = &rest[..rest.find("\n## ").unwrap_or(rest.len())];
        let anchor = format!("(#wayglass-{})", c.replace(' ', "-"));
        if !doc.contains(&anchor) {
            missing.push(format!("the index does not link {anchor}"));
        }
        let out = Command::new(env!("CARGO_BIN_EXE_wayglass"))
            .args(c.split(' '))
            .arg("--help")
            .output()
            .unwrap();
        assert!(out.status.success(), "{c} --help");
        let help = String::from_utf8_lossy(&out.stdout);
        // The options: words starting "--" at the start of a help line.
        let options: Vec<&str> = help
            .lines()
            .filter_map(|l| {
                l.trim_start()
                    .strip_prefix("-h, ")
                    .map_or(Some(l), |_| None)
            })
            .filter_map(|l| {
                let w = l.trim_start().split([' ', ',']).next()?;
                w.starts_with("--").then_some(w)
            })
            .filter(|w| *w != "--help")
            .collect();
        assert!(
            !options.is_empty() || c == "map info",
            "{c}: no options read"
        );
        // Frame and walk options may be named in their shared sections.
        let shared = |o: &str| {
            let frame = [
                "--display",
                "--stereo",
                "--background",
                "--layers",
                "--style",
                "--adapter",
            ];
            frame.contains(&o) && section.contains("[frame options](#frame-options)")
        };
        for o in options {
            if !section.contains(&format!("`{o}")) && !shared(o) {
                missing.push(format!("{c}: {o}"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "docs/commands.md lacks:\n{}",
        missing.join("\n")
    );
}
