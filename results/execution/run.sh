#!/bin/bash
# Regenerates results/execution.md: every shipped world of issue 15's acceptance (and
# parking without its stop, `--no-arrive`), seeds
# 0..N-1 (default 20), planned with the shipped settings (`scale` profile, the world's 3
# attempts, each attempt's plan executed open loop in rapier2d: an attempt succeeds only
# when its plan check and its execution pass). One JSON line per run in
# results/execution/runs.jsonl (resumable), then the table:
#
#   cargo build --release && results/execution/run.sh [N]
set -euo pipefail
cd "$(dirname "$0")/../.."
B=${B:-target/release/dmbd}
N=${1:-20}
OUT=results/execution/runs.jsonl
touch "$OUT"
# parking twice: as shipped (both cars end at rest, `arrive`) and as the paper poses it
for run in parking "parking --no-arrive" rush_hour circ_swap_8 rect_swap_8 multi_floor; do
  read -r w flag <<< "$run"
  for s in $(seq 0 $((N - 1))); do
    if grep -q "\"world\": \"$run\", \"seed\": $s," "$OUT"; then continue; fi
    # exit 1 is a failed plan or execution: recorded, not an error
    $B world "$w" --seed "$s" --threads 2 $flag --json > /tmp/dmbd-execution.json || [ $? -eq 1 ]
    python3 - "$run" "$s" >> "$OUT" <<'PY'
import json, sys
r = json.load(open("/tmp/dmbd-execution.json"))
ex = r.get("execution") or {}
print(json.dumps({
    "world": sys.argv[1], "seed": int(sys.argv[2]),
    "plan_success": r["success"], "execution_success": ex.get("success"),
    "attempts": r["attempts"], "infeasible_start": bool(r.get("infeasible_start")),
    "rapier_contacts": len(ex.get("contacts", [])),
    "max_depth_m": max([c["max_depth"] for c in ex.get("contacts", [])], default=0.0),
    "executed_final_speed": ex.get("final_speed"),
    "planning_time_s": r["planning_time_s"],
}))
PY
  done
done
python3 results/execution/table.py "$OUT" > results/execution.md
