#!/bin/sh
# make test-can: the tests that need a real kernel CAN stack, in a QEMU guest of Debian's stock kernel.
#   run-test-can.sh          set up (cached), compile the guest's numba kernels here, boot, run guest.sh, report
#   run-test-can.sh --check  say in one line why it cannot run here (exit 1), or nothing (exit 0)
# Where the guest cannot be had — not Linux x86_64, no apt-get, not root to install QEMU, no network for apt, a
# guest that does not boot — it says so in one line and exits 0 (CI stays green on such a machine); once the
# guest runs the tests, it exits with their status. The log goes to the terminal and to logs/test-can.log.
set -u
HERE=$(cd "$(dirname "$0")" && pwd)
REPO=$(cd "$HERE/../.." && pwd)
VENV=${VENV:-$REPO/.venv}
CACHE=${RIG_KERNEL_CAN_CACHE:-$HOME/.cache/rig-kernel-can}

why_not() {
    [ "$(uname -s)" = Linux ] || { echo "not Linux"; return; }
    [ "$(uname -m)" = x86_64 ] || { echo "not x86_64 (the guest is Debian's amd64 kernel)"; return; }
    command -v apt-get >/dev/null || { echo "no apt-get (the guest is built from Debian's packages)"; return; }
    if ! command -v qemu-system-x86_64 >/dev/null || ! command -v candump >/dev/null; then
        [ "$(id -u)" = 0 ] || { echo "qemu-system-x86 or can-utils missing and not root to install them"; return; }
    fi
    [ -x "$VENV/bin/python" ] || { echo "no $VENV (make install)"; return; }
}

reason=$(why_not)
if [ "${1:-}" = --check ]; then
    [ -z "$reason" ] || { echo "$reason"; exit 1; }
    exit 0
fi
[ -z "$reason" ] || { echo "test-can: not run here: $reason"; exit 0; }

mkdir -p "$REPO/logs"
LOG="$REPO/logs/test-can.log"
OUT=$(mktemp -d "${TMPDIR:-/tmp}/rig-test-can.XXXXXX")
trap 'rm -rf "$OUT"' EXIT
t0=$(date +%s)
{
    echo "test-can: $(date -u +%FT%TZ) on $(uname -n), $(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg)"
    if ! sh "$HERE/setup.sh" > "$OUT/setup.log" 2>&1; then
        cat "$OUT/setup.log"
        echo "test-can: not run here: the guest could not be set up ($(tail -1 "$OUT/setup.log"))"
        echo skip > "$OUT/status"
        exit 0
    fi
    cat "$OUT/setup.log"
    t=$(date +%s)
    # numba's cache is keyed to the CPU: the guest's (QEMU's -cpu max) is not the host's. Portable code
    # (NUMBA_CPU_NAME=generic) compiled here, into a cache of its own, is what the guest loads.
    NUMBA_CPU_NAME=generic NUMBA_CACHE_DIR="$CACHE/numba" nice -n 10 "$VENV/bin/python" - <<'PY' || exit 1
from rig.controllers import controller_class, controller_names
from rig.drivers import backend_class, backend_names
for name in controller_names():
    controller_class(name).warm_up()
for name in backend_names():
    backend_class(name).warm_up()
PY
    echo "test-can: the guest's numba kernels ready (portable, $CACHE/numba) in $(( $(date +%s) - t )) s"
    cat > "$OUT/settings.sh" <<EOS
REPO='$REPO'
VENV='$VENV'
OUT='$OUT'
NUMBA_CACHE_DIR='$CACHE/numba'
EOS
    cat > "$OUT/run.sh" <<EOS
exec /bin/sh '$HERE/guest.sh' '$OUT/settings.sh'
EOS
    t=$(date +%s)
    { sh "$HERE/vmrun.sh" "$OUT/run.sh" "${RIG_TEST_CAN_TIMEOUT_S:-1200}"; echo $? > "$OUT/vm.status"; } 2>&1 \
        | tee "$OUT/console.log"
    status=$(cat "$OUT/vm.status")
    if [ "$status" = 125 ] && ! grep -q "rig-guest: running" "$OUT/console.log"; then
        echo "test-can: not run here: the guest did not boot ($(grep -v '^\s*$' "$OUT/console.log" | tail -1))"
        echo skip > "$OUT/status"
        exit 0
    fi
    echo "$status" > "$OUT/status"
    echo "test-can: guest $(( $(date +%s) - t )) s, whole target $(( $(date +%s) - t0 )) s wall; exit $status"
} 2>&1 | tee "$LOG"
status=$(cat "$OUT/status" 2>/dev/null || echo 1)
[ "$status" = skip ] && exit 0
exit "$status"
