#!/bin/bash
# Arrive and stop on the shipped parking world (issue 15): every seed planned with the
# shipped settings (the `scale` profile, 3 attempts, open-loop execution in rapier2d), once
# as shipped (`arrive`: both cars end at rest) and once with `--no-arrive` (the paper's
# task). One JSON line per run in results/arrive/runs.jsonl (resumable), then the table
# in results/arrive.md:
#
#   cargo build --release && results/arrive/run.sh [SEEDS]     # SEEDS default 20
set -euo pipefail
cd "$(dirname "$0")/../.."
B=${B:-target/release/dmbd}
N=${1:-20}
OUT=results/arrive/runs.jsonl
touch "$OUT"
for variant in arrive no-arrive; do
  flag=""
  [ "$variant" = no-arrive ] && flag="--no-arrive"
  for s in $(seq 0 $((N - 1))); do
    if grep -q "\"variant\": \"$variant\", \"seed\": $s," "$OUT"; then continue; fi
    # exit 1 is a failed plan or execution: recorded, not an error
    $B world parking --seed "$s" --threads 2 $flag --json > /tmp/dmbd-arrive.json || [ $? -eq 1 ]
    python3 - "$variant" "$s" >> "$OUT" <<'PY'
import json, sys
r = json.load(open("/tmp/dmbd-arrive.json"))
ex = r.get("execution") or {}
print(json.dumps({
    "variant": sys.argv[1], "seed": int(sys.argv[2]),
    "plan_success": r["success"], "execution_success": ex.get("success"),
    "attempts": r["attempts"], "infeasible_start": bool(r.get("infeasible_start")),
    "executed_final_speed": ex.get("final_speed"),
    "executed_goal_distance": ex.get("goal_distance"),
    "rapier_contacts": len(ex.get("contacts", [])),
    "planning_time_s": r["planning_time_s"],
}))
PY
  done
done
python3 results/arrive/table.py "$OUT" > results/arrive.md
