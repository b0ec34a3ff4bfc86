#!/usr/bin/env bash
# The demo: every method on the simulated bench, end to end through the daemon: a bistable-spring
# characterization, a durability run, a calibration (load frame, then a batch of springs), a fold row (and
# the thesis's row imported and calibrated from its dataset file) and a tracked mechanism motion run.
# Usage: demo.sh OUTDIR   (METABENCH_BIN: folder holding metabench and metabenchd)
set -euo pipefail
out=${1:-demo}
bin=${METABENCH_BIN:-build/daemon}
mkdir -p "$out"

# Starts a daemon on a fresh database: start_daemon NAME CONFIG [metabenchd options]; sets METABENCH_SERVER.
daemons=()
trap 'kill "${daemons[@]}" 2>/dev/null; wait "${daemons[@]}" 2>/dev/null || true' EXIT
start_daemon() {
  local name=$1 config=$2
  shift 2
  rm -f "$out/$name.db" "$out/$name.db-wal" "$out/$name.db-shm" "$out/$name.db.token"
  "$bin/metabenchd" --config "$config" --db "$out/$name.db" --listen 127.0.0.1:0 "$@" \
    >"$out/$name.out" 2>"$out/$name.log" &
  local pid=$!
  daemons+=("$pid")
  for _ in $(seq 100); do
    grep -q '^listening on' "$out/$name.out" 2>/dev/null && break
    kill -0 "$pid" 2>/dev/null || { cat "$out/$name.log"; exit 1; }
    sleep 0.1
  done
  export METABENCH_SERVER=$(sed -n 's/^listening on //p' "$out/$name.out")
}

start_daemon demo config/bench.sim.toml
mb="$bin/metabench"

echo "== metabenchd on the simulated bench at $METABENCH_SERVER"
"$mb" status
echo
echo "== register a printed bit-cell spring (nominal design; the virtual print is stiffer and lossy)"
id=$("$mb" specimen add --type bistable_spring --label DEMO-1 --material PLA --batch demo --json |
  sed -n 's/^  "id": \([0-9]*\),*/\1/p')
"$mb" specimen show "$id"
echo
echo "== characterize it: approach, push through the snap, return"
"$mb" run spring --specimen "$id" --set speed_mm_s=2 --wait
run=$("$mb" runs --limit 1 --json | sed -n 's/^ *"id": \([0-9]*\),*/\1/p' | head -1)
echo
"$mb" report "$run" -o "$out/spring-report.svg"
"$mb" report "$run" -o "$out/spring-report.png"
"$mb" export "$run" --format csv -o "$out/spring-samples.csv"
echo
echo "== durability: cycle a second print until it wears out (a second daemon, in simulated time)"
start_daemon durability config/bench.sim.toml --time simulated
id=$("$mb" specimen add --type bistable_spring --label DEMO-2 --material PLA --batch demo --json |
  sed -n 's/^  "id": \([0-9]*\),*/\1/p')
"$mb" run durability --specimen "$id" --set cycles=100000 --set stop_drop_pct=10 --wait
run=$("$mb" runs --limit 1 --json | sed -n 's/^ *"id": \([0-9]*\),*/\1/p' | head -1)
"$mb" report "$run" -o "$out/durability-report.png"
"$mb" export "$run" --what cycles -o "$out/durability-cycles.csv"
echo
echo "== calibration: the load frame first, then six springs of one batch; fit on four, check on the other two"
start_daemon calibration config/bench.sim.toml --time simulated
"$mb" calibrate-frame
runs=()
for geometry in "arm_angle_deg=20" "arm_angle_deg=25" "arm_angle_deg=30" "arm_angle_deg=35" "arm_angle_deg=40" \
  "arm_angle_deg=30 --set thickness_mm=0.2"; do
  id=$("$mb" specimen add --type bistable_spring --material PLA --batch demo-cal --set $geometry --json |
    sed -n 's/^  "id": \([0-9]*\),*/\1/p')
  runs+=("$("$mb" run spring --specimen "$id" --wait --json | sed -n 's/^  "id": \([0-9]*\),*/\1/p' | head -1)")
done
"$mb" calibrate --model bit-cell --runs "${runs[0]},${runs[1]},${runs[2]},${runs[3]}" \
  --validate-runs "${runs[4]},${runs[5]}" --note "demo batch"
echo
echo "== a new run of the batch predicts with the calibration"
"$mb" run spring --specimen "$id" --wait
echo
echo "== fold row: the thesis's four cells (hinges 0.6, 0.8, 0.4, 1.0 mm), compressed until every cell has folded"
id=$("$mb" specimen add --type fold_row --label DEMO-ROW --material ninjaflex --batch demo \
  --set hinge_thickness_mm=0.6,0.8,0.4,1.0 --json | sed -n 's/^  "id": \([0-9]*\),*/\1/p')
"$mb" run fold --specimen "$id" --wait
run=$("$mb" runs --limit 1 --json | sed -n 's/^ *"id": \([0-9]*\),*/\1/p' | head -1)
"$mb" report "$run" -o "$out/fold-report.png"
"$mb" export "$run" --format csv -o "$out/fold-samples.csv"
echo
echo "== the thesis's own row (Fig. 6.11) from its dataset file, and the NinjaFlex fold calibration fitted from it"
run=$("$mb" import --dataset config/datasets/thesis_fig6_11_fold_row.json --json | sed -n 's/^  "id": \([0-9]*\),*/\1/p')
"$mb" calibrate --model fold-row --runs "$run" --scope material=ninjaflex \
  --note "the thesis's Fig. 6.11 row, config/datasets/thesis_fig6_11_fold_row.json"
echo
echo "== mechanism: a four-bar whose handle the stage drives through a pin in a slot, four markers tracked by a"
echo "   tilted camera; a plate on the moving member hides one marker late in the stroke"
# The simulated bench with a camera, and its plane calibration from a virtual ChArUco board laid on the plane.
{
  cat config/bench.sim.toml
  cat <<EOF

[devices.camera]
driver = "sim-camera"
fps = 30
noise_sigma = 2
tilt_deg = 12
specimen_y_mm = 0
view_x_mm = -30
view_y_mm = 30

[tracking]
dictionary = "4x4_50"
calibration = "$out/sim-plane.yml"
EOF
} >"$out/bench.camera.toml"
"$mb" track-calibrate --sim-bench "$out/bench.camera.toml" --board 9x5 --square-mm 16 --marker-mm 12 \
  --dictionary 5x5_50 --at -30,10 -o "$out/sim-plane.yml" 2>/dev/null
start_daemon motion "$out/bench.camera.toml" --time simulated
id=$("$mb" specimen add --type mechanism --label DEMO-FOURBAR --mechanism config/mechanisms/four_bar_flap.json \
  --set cell_size_mm=20 --set marker_id_base=20 --batch demo --json | sed -n 's/^  "id": \([0-9]*\),*/\1/p')
"$mb" run motion --specimen "$id" --wait
run=$("$mb" runs --limit 1 --json | sed -n 's/^ *"id": \([0-9]*\),*/\1/p' | head -1)
"$mb" report "$run" -o "$out/motion-report.png"
"$mb" export "$run" --what tracks --format csv -o "$out/motion-tracks.csv"
echo
echo "Results are in $out/: spring-report.svg, spring-report.png (the picture), spring-samples.csv (raw samples),"
echo "durability-report.png and durability-cycles.csv (per-cycle table), fold-report.png and fold-samples.csv,"
echo "motion-report.png and motion-tracks.csv (tracked and true marker paths), demo.db, durability.db,"
echo "calibration.db and motion.db (SQLite; see README 'Database schema')."
