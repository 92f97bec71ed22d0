#!/usr/bin/env bash
# Wheel smoke test: build a wheel from this checkout (or take the one given), install
# it in a fresh virtual environment without the source tree, and run the two commands
# a user runs first from a directory outside the checkout, so that a module or a
# data file missing from the wheel fails here and not on a user's machine.
#
#   .ci/wheel_smoke.sh [WHEEL]
#
# PYTHON selects the interpreter that builds the wheel and creates the venv
# (default: python3 on PATH). Exits non-zero on the first failure.
set -euo pipefail

repo="$(cd "$(dirname "$0")/.." && pwd)"
python="${PYTHON:-python3}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

fail() {
    echo "wheel_smoke: FAIL: $*" >&2
    exit 1
}

if [[ $# -ge 1 ]]; then
    wheel="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
else
    echo "== wheel: build"
    # from a copy without build/ and *.egg-info: setuptools would put stale modules
    # left in build/lib into the wheel
    mkdir "$work/src"
    tar -C "$repo" --exclude=./.git --exclude=./build --exclude=./dist --exclude='*.egg-info' \
        --exclude='.venv*' --exclude=__pycache__ -cf - . | tar -C "$work/src" -xf -
    "$python" -m pip wheel --no-deps --quiet "$work/src" -w "$work/dist"
    wheel="$(ls "$work"/dist/edubot_opt-*.whl)"
fi
[[ -f "$wheel" ]] || fail "no wheel at $wheel"
echo "   $wheel"

echo "== wheel: install in a fresh venv"
"$python" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet "$wheel"
cli="$work/venv/bin/edubot-opt"
[[ -x "$cli" ]] || fail "the wheel installs no edubot-opt script"

# outside the checkout, so nothing is imported from the source tree
mkdir "$work/run"
cd "$work/run"
export MPLBACKEND=Agg

echo "== wheel: edubot-opt fixed-point --gait both --json"
rc=0
"$cli" fixed-point --gait both --json > fixed_point.json || rc=$?
[[ $rc -eq 0 ]] || fail "edubot-opt fixed-point --gait both --json exited with status $rc"
"$work/venv/bin/python" - fixed_point.json <<'EOF' || fail "fixed-point --json printed no successful result"
import json, sys

with open(sys.argv[1]) as fh:
    out = json.load(fh)
assert out["success"] is True and len(out["gaits"]) == 2, out.get("message")
print("   success:", out["message"])
EOF

echo "== wheel: edubot-opt figures --quick --out figures"
rc=0
"$cli" figures --quick --out figures > figures.log 2>&1 || rc=$?
if [[ $rc -ne 0 ]]; then
    tail -n 20 figures.log >&2
    fail "edubot-opt figures --quick exited with status $rc"
fi
for f in table1_comparison.png summary.md; do
    [[ -s "figures/$f" ]] || { ls -l figures >&2 || true; fail "figures --quick wrote no figures/$f"; }
done
echo "   $(ls figures | wc -l) files, table1_comparison.png and summary.md present"

echo "== wheel: smoke test passed"
