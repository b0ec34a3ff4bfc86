#!/usr/bin/env bash
# The demo: a bistable-spring characterization on the simulated bench, end to end through the daemon.
# Usage: demo.sh OUTDIR   (METABENCH_BIN: folder holding metabench and metabenchd)
set -euo pipefail
out=${1:-demo}
bin=${METABENCH_BIN:-build/daemon}
mkdir -p "$out"
rm -f "$out"/demo.db "$out"/demo.db-wal "$out"/demo.db-shm "$out"/demo.db.token

"$bin/metabenchd" --config config/bench.sim.toml --db "$out/demo.db" --listen 127.0.0.1:0 \
  >"$out/metabenchd.out" 2>"$out/metabenchd.log" &
daemon=$!
trap 'kill $daemon 2>/dev/null; wait $daemon 2>/dev/null || true' EXIT
for _ in $(seq 100); do
  grep -q '^listening on' "$out/metabenchd.out" 2>/dev/null && break
  kill -0 $daemon 2>/dev/null || { cat "$out/metabenchd.log"; exit 1; }
  sleep 0.1
done
export METABENCH_SERVER=$(sed -n 's/^listening on //p' "$out/metabenchd.out")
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
rm -f "$out"/durability.db "$out"/durability.db-wal "$out"/durability.db-shm "$out"/durability.db.token
"$bin/metabenchd" --config config/bench.sim.toml --time simulated --db "$out/durability.db" \
  --listen 127.0.0.1:0 >"$out/durability.out" 2>"$out/durability.log" &
cycler=$!
trap 'kill $daemon $cycler 2>/dev/null; wait $daemon $cycler 2>/dev/null || true' EXIT
for _ in $(seq 100); do
  grep -q '^listening on' "$out/durability.out" 2>/dev/null && break
  kill -0 $cycler 2>/dev/null || { cat "$out/durability.log"; exit 1; }
  sleep 0.1
done
export METABENCH_SERVER=$(sed -n 's/^listening on //p' "$out/durability.out")
id=$("$mb" specimen add --type bistable_spring --label DEMO-2 --material PLA --batch demo --json |
  sed -n 's/^  "id": \([0-9]*\),*/\1/p')
"$mb" run durability --specimen "$id" --set cycles=100000 --set stop_drop_pct=10 --wait
run=$("$mb" runs --limit 1 --json | sed -n 's/^ *"id": \([0-9]*\),*/\1/p' | head -1)
"$mb" report "$run" -o "$out/durability-report.png"
"$mb" export "$run" --what cycles -o "$out/durability-cycles.csv"
echo
echo "== fold row: the thesis's four cells (hinges 0.6, 0.8, 0.4, 1.0 mm), compressed until every cell has folded"
id=$("$mb" specimen add --type fold_row --label DEMO-ROW --material ninjaflex --batch demo \
  --set hinge_thickness_mm=0.6,0.8,0.4,1.0 --json | sed -n 's/^  "id": \([0-9]*\),*/\1/p')
"$mb" run fold --specimen "$id" --wait
run=$("$mb" runs --limit 1 --json | sed -n 's/^ *"id": \([0-9]*\),*/\1/p' | head -1)
"$mb" report "$run" -o "$out/fold-report.png"
"$mb" export "$run" --format csv -o "$out/fold-samples.csv"
echo
echo "Results are in $out/: spring-report.svg, spring-report.png (the picture), spring-samples.csv (raw samples),"
echo "durability-report.png and durability-cycles.csv (per-cycle table), fold-report.png and fold-samples.csv,"
echo "demo.db and durability.db (SQLite; see README 'Database schema')."
