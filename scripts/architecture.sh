#!/bin/sh
# Regenerates the architecture pictures: their Graphviz sources docs/architecture-*.dot from the
# code (`swarm architecture`: the crates from cargo metadata, the processes and their services),
# then the SVGs the README shows. Needs Graphviz (`apt-get install -y graphviz`).
# tools/tests/architecture.rs fails when a source is stale or an SVG misses a crate or process.
# Usage: scripts/architecture.sh [--png]   (--png also writes PNGs to target/architecture/ for a look)
set -eu
cd "$(dirname "$0")/.."
command -v dot >/dev/null 2>&1 || { echo "architecture.sh: Graphviz 'dot' not found (apt-get install -y graphviz)" >&2; exit 1; }
# (the whole workspace, as the tests build it: building one package alone would rebuild the others)
cargo build --release -q --workspace --bins
"${CARGO_TARGET_DIR:-target}/release/swarm" architecture
for src in docs/architecture-*.dot; do
    out="${src%.dot}.svg"
    dot -Tsvg "$src" -o "$out"
    echo "wrote $out"
    if [ "${1:-}" = "--png" ]; then
        mkdir -p target/architecture
        png="target/architecture/$(basename "${src%.dot}").png"
        if command -v rsvg-convert >/dev/null 2>&1; then rsvg-convert "$out" -o "$png"; else dot -Tpng "$src" -o "$png"; fi
        echo "wrote $png"
    fi
done
