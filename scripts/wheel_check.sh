#!/usr/bin/env bash
# The product as a user gets it: an sdist built from the checkout, the wheel built from that sdist (so the sdist is
# complete too), the wheel installed into a fresh venv outside the checkout, then run from an empty directory.
# Usage: scripts/wheel_check.sh PYTHON   (the venv's python, which has `build`)
set -euo pipefail
PY="${1:?usage: scripts/wheel_check.sh PYTHON}"
REPO="$(cd "$(dirname "$0")/.." && pwd)"
WORK="$(mktemp -d /tmp/rig-wheel-check.XXXXXX)"
trap 'rm -rf "$WORK"' EXIT
cd "$REPO"
"$PY" -m build --outdir "$WORK/dist" . > "$WORK/build.log" 2>&1 || { cat "$WORK/build.log"; exit 1; }
WHEEL="$(ls "$WORK"/dist/rig-*.whl)"
SDIST="$(ls "$WORK"/dist/rig-*.tar.gz)"
# The listing is read once into a file: `unzip -l | grep -q` under pipefail fails whenever grep stops reading
# before unzip has written everything (SIGPIPE), which is a race that a loaded CI box loses.
unzip -l "$WHEEL" > "$WORK/listing.txt"
echo "built $(basename "$SDIST") and $(basename "$WHEEL") ($(tail -1 "$WORK/listing.txt" | awk '{print $2}') files)"
for must in rig/cli/__init__.py rig/drivers/can/daq.dbc rig/drivers/can/demo_io.dbc rig/drivers/canopen/rig_daq401.eds \
    rig/py.typed rig/plant/presets/faithful.yaml rig/profiles/paper/sine_025hz.yaml rig/profiles/stations/canopen_demo.yaml; do
    grep -q " $must\$" "$WORK/listing.txt" || { echo "the wheel lacks $must"; exit 1; }
done
"$PY" -m venv "$WORK/venv"
"$WORK/venv/bin/python" -m pip install --quiet --disable-pip-version-check "$WHEEL"
mkdir "$WORK/elsewhere"
cd "$WORK/elsewhere"
export PATH="$WORK/venv/bin:$PATH"
set -x
rig --version
rig list > "$WORK/list.txt"
grep -q "paper/sine_025hz " "$WORK/list.txt"
rc=0; rig run paper/sine_025hz --set duration_s=4 --set metrics.window_s=2 --rerun off --out "$WORK/run" || rc=$?
test "$rc" -le 1 && test -f "$WORK/run/record.json"
rig check controller arnnc > /dev/null
# the report's templates are package data: a page from the installed wheel, and the JSON Schemas from its models
rig report "$WORK/run" > /dev/null && grep -q "<h2>Events</h2>" "$WORK/run/report.html"
rig schema profile | grep -q '"title": "a rig test profile (YAML)"'
# a campaign file of the user's own naming a shipped profile by name, run from outside the checkout
printf 'schema_version: 1\nname: named\nprofiles: [paper/sine_025hz]\ncontrollers: [baseline]\nseeds: [1]\noverrides: [duration_s=1, metrics.window_s=0.5]\n' > named.yaml
rc=0; rig campaign named.yaml --out "$WORK/campaign" || rc=$?
test "$rc" -le 1 && test -f "$WORK/campaign/campaign.parquet"
rig list --dbc | grep -q "daq.dbc"
# the shipped CANopen and DBC demo stations find their EDS and DBC inside the installed package
for st in canopen_demo dbc_demo; do
    rc=0; rig run paper/sine_025hz --station "stations/$st" --set duration_s=1 --set metrics.window_s=0.5 --rerun off \
        --out "$WORK/$st" || rc=$?
    test "$rc" -le 1 && test -f "$WORK/$st/bus.log"
done
! python -c "import drivers" 2> /dev/null
! python -c "import controllers" 2> /dev/null
python -W error::DeprecationWarning -c "import rig.cli, rig.tools.check" 
set +x
echo "wheel check: PASS (rig $(rig --version | awk '{print $2}') from $(basename "$WHEEL"), installed outside the checkout)"
