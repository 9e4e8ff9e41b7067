#!/usr/bin/env bash
# Build sea-hil's wheel, install it into a fresh venv outside the checkout, and run it from there:
# the package must carry its DBC, configs, scenarios and layout (sea_hil/resources.py), byte for
# byte the checkout's top-level files. Used by .ci/run; needs the project's .venv (make test).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
python="${PYTHON:-python3}"

"$root/.venv/bin/python" -m pip wheel --quiet --no-deps -w "$work/dist" "$root"
"$python" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet "$work"/dist/*.whl
cd "$work"  # nothing of the checkout on the path from here on

"$work/venv/bin/python" - "$root" <<'PY'
import sys
from pathlib import Path
import sea_hil
from sea_hil import resources
root = Path(sys.argv[1])
assert root not in Path(sea_hil.__file__).parents, f"imported from the checkout: {sea_hil.__file__}"
pairs = [(resources.dbc_path(), root / "firmware_protocol" / "sea_rig.dbc")]
src = root / "configs"
pairs += [(resources.config_dir() / p.relative_to(src), p) for p in src.rglob("*") if p.is_file()]
for installed, source in pairs:
    assert installed.read_bytes() == source.read_bytes(), f"{installed} differs from {source}"
print(f"check_wheel: {len(pairs)} data files in the wheel equal the checkout's")
PY
"$work/venv/bin/sea-hil" --version
"$work/venv/bin/sea-hil" run --duration 1 --no-log --quiet
"$work/venv/bin/sea-hil" experiment paper --short --out "$work/paper" --quiet
test -s "$work/paper/report.md"
echo "check_wheel: ok"
