//! The committed fuzz corpus, replayed on stable through the same reader
//! table the fuzz targets run (`tests/common/readers.rs`): what fuzzing
//! found stays fixed in CI. The corpus is one archive per target,
//! `fuzz/corpus/<target>.tar.gz` (`fuzz/corpus.sh` packs and unpacks it),
//! read here entry by entry without unpacking. A target without an archive,
//! or with an empty one, fails.

use std::io::Read;
use std::path::{Path, PathBuf};

#[path = "../common/readers.rs"]
mod readers;

fn archive(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("fuzz/corpus/{target}.tar.gz"))
}

/// Every regular file in a target's archive, as (name, bytes), in the
/// archive's (sorted) order.
fn corpus_of(target: &str) -> Vec<(String, Vec<u8>)> {
    let path = archive(target);
    let file = std::fs::File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut tar = tar::Archive::new(flate2::read::GzDecoder::new(file));
    let mut out = Vec::new();
    for entry in tar.entries().unwrap() {
        let mut entry = entry.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        if !entry.header().entry_type().is_file() {
            continue;
        }
        let name = entry.path().unwrap().display().to_string();
        let mut bytes = Vec::new();
        entry.read_to_end(&mut bytes).unwrap();
        out.push((name, bytes));
    }
    out
}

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
        assert!(
            !corpus_of(t).is_empty(),
            "fuzz/corpus/{t}.tar.gz is missing or empty"
        );
    }
}

#[test]
fn the_corpus_replays_without_a_panic() {
    let mut files = 0;
    for t in readers::TARGETS {
        for (name, bytes) in corpus_of(t) {
            // A panic names the entry that caused it.
            let r = std::panic::catch_unwind(|| readers::run(t, &bytes));
            assert!(r.is_ok(), "{t}.tar.gz: {name} panicked");
            files += 1;
        }
    }
    // 21,772 files when the corpus was packed (December 23): a corpus
    // that shrinks by much more than cmin would do has lost its archive.
    assert!(files > 15_000, "only {files} corpus files replayed");
}
