#!/usr/bin/env bash
# The test command: make (or reuse) .venv, install gripdrive with its test extra, lint, run the suite,
# then the hardware-in-loop (vcan) suite on a real kernel vcan — natively where the kernel has SocketCAN,
# otherwise inside a small QEMU VM (scripts/vcanvm/). Exits non-zero on any failure, including
# "no tests collected".
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

# Python 3.11 first (pybullet ships wheels for it), then 3.12 and 3.13 (pip builds pybullet from its sdist:
# a C++ compiler and ~5 min on two cores); $PYTHON overrides. A name that exists but does not run (a pyenv
# shim for a version not selected) is skipped.
usable() { "$1" -c 'import sys; sys.exit(not ((3, 11) <= sys.version_info[:2] <= (3, 13)))' >/dev/null 2>&1; }
PY=${PYTHON:-}
if [ -z "$PY" ]; then
    for candidate in python3.11 python3.12 python3.13 python3; do
        if usable "$candidate"; then PY=$candidate; break; fi
    done
fi
if [ -z "$PY" ] || ! usable "$PY"; then
    echo "scripts/test.sh: needs Python 3.11, 3.12 or 3.13 (set PYTHON=...)" >&2
    exit 1
fi
if ! "$PY" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' && ! command -v c++ >/dev/null; then
    echo "scripts/test.sh: $PY needs a C++ compiler to build pybullet (apt-get install g++)" >&2
    exit 1
fi
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test]'

# The browser tests drive a headless Chromium from Debian's packages; install it where it is missing (as root,
# like the vcan VM's packages), then require it, so a CI run cannot skip them silently.
if ! command -v chromium >/dev/null && ! command -v chromium-browser >/dev/null; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "== installing chromium (headless browser tests)"
        (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
            chromium) >/dev/null
    fi
fi
if command -v chromium >/dev/null || command -v chromium-browser >/dev/null; then
    export GRIPDRIVE_REQUIRE_BROWSER=1
else
    echo "scripts/test.sh: no Chromium and no root to install it: the browser tests are skipped" >&2
fi

echo "== ruff, mypy"
.venv/bin/ruff check gripdrive sim_devices tests benchmarks
.venv/bin/mypy gripdrive sim_devices

echo "== pytest (unit and integration)"
set +e
.venv/bin/python -m pytest -q "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then echo "pytest collected no tests: failing" >&2; exit 1; fi
[ "$rc" -eq 0 ] || exit "$rc"

if [ -x scripts/vcan-tests.sh ]; then
    echo "== pytest -m vcan (hardware-in-loop on a kernel vcan)"
    scripts/vcan-tests.sh
fi
