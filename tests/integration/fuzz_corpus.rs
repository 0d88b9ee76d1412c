//! The committed fuzz corpus (`fuzz/corpus/<target>/`), replayed on stable
//! through the same reader table the fuzz targets run
//! (`tests/common/readers.rs`): what fuzzing found stays fixed in CI. A
//! target without a corpus fails.

use std::path::Path;

#[path = "../common/readers.rs"]
mod readers;

#[test]
fn every_fuzz_target_has_its_file_and_a_corpus() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    for t in readers::TARGETS {
        let src = std::fs::read_to_string(root.join(format!("fuzz_targets/{t}.rs")))
            .unwrap_or_else(|e| panic!("fuzz target {t}: {e}"));
        assert!(src.contains(&format!("readers::run(\"{t}\"")), "{t}");
        assert!(
            manifest.contains(&format!("name = \"{t}\"")),
            "{t} in fuzz/Cargo.toml"
        );
        let n = std::fs::read_dir(root.join("corpus").join(t))
            .map(|d| d.count())
            .unwrap_or(0);
        assert!(n > 0, "fuzz/corpus/{t} is missing or empty");
    }
}

#[test]
fn the_corpus_replays_without_a_panic() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    let mut files = 0;
    for t in readers::TARGETS {
        let Ok(dir) = std::fs::read_dir(root.join(t)) else {
            continue;
        };
        let mut paths: Vec<_> = dir.filter_map(|e| e.ok().map(|e| e.path())).collect();
        paths.sort();
        for p in paths {
            let bytes = std::fs::read(&p).unwrap();
            // A panic names the file that caused it.
            let r = std::panic::catch_unwind(|| readers::run(t, &bytes));
            assert!(r.is_ok(), "{} panicked", p.display());
            files += 1;
        }
    }
    assert!(files > 0);
}
