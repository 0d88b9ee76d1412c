#!/usr/bin/env bash
# The fuzz corpus is committed as one archive per target,
# fuzz/corpus/<target>.tar.gz (a clone stays a few hundred files); cargo
# test replays the archives as they are (tests/integration/fuzz_corpus.rs).
#   fuzz/corpus.sh unpack   archives -> fuzz/corpus/<target>/ (ignored by git), for cargo fuzz
#   fuzz/corpus.sh pack     fuzz/corpus/<target>/ -> archives, byte for byte reproducible
set -euo pipefail
cd "$(dirname "$0")/corpus"
case "${1:-}" in
  unpack)
    for a in *.tar.gz; do
      t=${a%.tar.gz}
      rm -rf "$t" && mkdir "$t"
      tar -xzf "$a" -C "$t"
    done ;;
  pack)
    for d in */; do
      t=${d%/}
      # Sorted names, no owners, no times: the same files give the same bytes.
      tar --sort=name --mtime=@0 --owner=0 --group=0 --numeric-owner \
        --format=ustar -cf - -C "$t" . | gzip -n -9 > "$t.tar.gz.tmp"
      mv "$t.tar.gz.tmp" "$t.tar.gz"
    done ;;
  *) echo "usage: fuzz/corpus.sh unpack|pack" >&2; exit 2 ;;
esac
