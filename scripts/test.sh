#!/usr/bin/env bash
# The test command: make (or reuse) .venv, install gripdrive with its test extra, lint, run the suite,
# then the hardware-in-loop (vcan) suite on a real kernel vcan — natively where the kernel has SocketCAN,
# otherwise inside a small QEMU VM (scripts/vcanvm/). Exits non-zero on any failure, including
# "no tests collected".
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test]'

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
