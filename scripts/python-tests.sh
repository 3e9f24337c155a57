#!/usr/bin/env bash
# The Python package's tests (issue 21, docs/python.md): a virtual
# environment with maturin, pytest, trimesh and tqdm from PyPI; the wheel
# that `maturin build --release` makes of python/ (it reuses the release
# build of the crate in target/), installed with its dependencies; then
# pytest python/tests against the command line built beside it.
#
#   scripts/python-tests.sh [VENV]
#
# VENV: a virtual environment to create or reuse (default: a fresh one in
# a temporary folder, removed afterwards). Needs the real scans
# (FACECORPUS_SAMPLES, default ../shared/data).
set -euo pipefail
cd "$(dirname "$0")/.."
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
venv="${1:-$tmp/venv}"
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
timeout 600 "$venv/bin/pip" install --quiet --disable-pip-version-check \
  "maturin>=1.5,<2" pytest trimesh tqdm
cargo build --release --locked --bin build-corpus
( cd python && "$venv/bin/maturin" build --release --locked --out "$tmp/wheels" )
timeout 600 "$venv/bin/pip" install --quiet --disable-pip-version-check --force-reinstall \
  "$tmp"/wheels/facecorpus-*.whl
# The installed package, not the source folder, is what the tests import.
( cd "$tmp" && "$venv/bin/python" -c "import facecorpus; print('facecorpus', facecorpus.__version__, 'from', facecorpus.__file__)" )
FACECORPUS_BIN="${FACECORPUS_BIN:-$PWD/${CARGO_TARGET_DIR:-target}/release/build-corpus}" \
  "$venv/bin/python" -m pytest -q -p no:cacheprovider --rootdir "$tmp" python/tests
