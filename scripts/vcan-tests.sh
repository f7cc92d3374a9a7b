#!/usr/bin/env bash
# Hardware-in-loop tests (pytest marker "vcan") on a real kernel vcan bus.
#  * The kernel has SocketCAN (a Linux laptop): bring up vcan0 (needs root for modprobe/ip) and run there.
#  * It has none (containers, many CI runners, WSL2): boot a small QEMU VM with Debian's kernel
#    (scripts/vcanvm/setup.sh, ~1 min the first time, cached in ~/.cache/vcanvm) and run them inside.
# Never skips: if neither works, this fails.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
PY=$PWD/.venv/bin/python
CHANNEL=${GRIPDRIVE_VCAN:-vcan0}
TESTS=(tests/test_hil_vcan.py tests/test_can_conformance.py)
PYTEST_ARGS=(-m vcan -q -p no:cacheprovider -o addopts= "${TESTS[@]}")

native_vcan() {
    [ -e "/sys/class/net/$CHANNEL" ] && return 0
    { modprobe vcan && ip link add dev "$CHANNEL" type vcan && ip link set up "$CHANNEL"; } >/dev/null 2>&1
}

if [ "${GRIPDRIVE_FORCE_VM:-0}" != 1 ] && native_vcan; then
    echo "vcan: native $CHANNEL"
    exec "$PY" -m pytest "${PYTEST_ARGS[@]}"
fi

echo "vcan: this kernel has no SocketCAN; running the HIL suite in a QEMU VM (Debian kernel)"
export VCANVM_HOME=${VCANVM_HOME:-${XDG_CACHE_HOME:-${HOME:-/tmp}/.cache}/vcanvm}
bash scripts/vcanvm/setup.sh
export GRIPDRIVE_IN_VM=1 VCANVM_TIMEOUT=${VCANVM_TIMEOUT:-900}
exec scripts/vcanvm/vm-run.sh "$PY" -m pytest "${PYTEST_ARGS[@]}"
