#!/bin/sh
# What make test-can runs inside the guest, as root, with the host's / as its root (run-test-can.sh writes the
# settings it reads: REPO, VENV, OUT, NUMBA_CACHE_DIR). Python and every tool come from the host's files; the CAN
# stack is the guest kernel's own.
set -u
. "$1"
cd "$REPO"
export NUMBA_CPU_NAME=generic NUMBA_CACHE_DIR  # load the portable kernels the host compiled, compile none here
# temporary files on the guest's own tmpfs: over 9p an open file that has been unlinked cannot be truncated
# (ENOENT), which is how pytest's output capture keeps its files
export TMPDIR=/run/rig-tmp
mkdir -p "$TMPDIR"
say() { echo "== $*"; }

say "the guest's kernel and its CAN interfaces"
uname -srm
ip -details link show vcan0
ip -details link show vcan1

say "can-utils on the kernel stack: cansend → candump -L"
candump -L -n 1 vcan0 > "$OUT/cansend.log" &
dump=$!
while kill -0 "$dump" 2>/dev/null; do cansend vcan0 123#DEADBEEF; sleep 0.2; done  # until candump has one
cat "$OUT/cansend.log"

say "rig daq-emulator on vcan1: the DAQ of the tests, a process of its own (its imports overlap pytest's)"
"$VENV/bin/rig" daq-emulator -i socketcan -c vcan1 2> "$OUT/emulator.log" &
emu=$!

say "pytest -m kernel_can: the tests that need a real channel"
# (without hypothesis's plugin: these tests use none, and every import is ~25× slower under emulation)
RIG_TEST_CAN_CHANNEL=vcan0 RIG_TEST_DAQ_CHANNEL=vcan1 RIG_TEST_DAQ_LOG="$OUT/emulator.log" \
    "$VENV/bin/python" -m pytest -v -rA -p no:cacheprovider -p no:hypothesispytest -m kernel_can --durations=0 \
    tests/drivers/can/test_can.py tests/drivers/can/test_kernel_can.py tests/drivers/canopen/test_canopen_kernel.py
status=$?

# SIGTERM: this shell started the emulator with SIGINT ignored (as every shell starts its background jobs)
kill -TERM "$emu" 2>/dev/null
wait "$emu"
say "rig daq-emulator's log"
cat "$OUT/emulator.log"
say "pytest exited $status"
exit "$status"
