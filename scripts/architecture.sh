#!/bin/sh
# Regenerates the architecture pictures docs/architecture-*.svg from their Graphviz sources
# docs/architecture-*.dot. Needs Graphviz (`apt-get install -y graphviz`).
# Usage: scripts/architecture.sh [--png]   (--png also writes PNGs to target/architecture/ for a look)
set -eu
cd "$(dirname "$0")/.."
command -v dot >/dev/null 2>&1 || { echo "architecture.sh: Graphviz 'dot' not found (apt-get install -y graphviz)" >&2; exit 1; }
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
