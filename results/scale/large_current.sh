#!/usr/bin/env bash
# The 50-robot swaps under the current default (results/scale.md, "Follow-up: the default
# since 6275bc9"): one planning attempt, seeds 0-9, one JSON line per run with the verdict,
# the planning time, the colliding robot-robot steps, the between-step contacts and the
# robots failing their own check at each repair check. Resumable. One thread per run, so
# that two runs can share the two cores (plans do not depend on the thread count; times
# measured that way are not comparable with 2-thread times).
# Usage: results/scale/large_current.sh [world ...]   (default circ_swap_50 rect_swap_50)
set -euo pipefail
cd "$(dirname "$0")/../.."
B=${B:-target/release/dmbd}
O=${O:-results/scale/default_yield30/large}
mkdir -p "$O"
worlds=("$@")
[ ${#worlds[@]} -eq 0 ] && worlds=(circ_swap_50 rect_swap_50)
for w in "${worlds[@]}"; do
  for s in 0 1 2 3 4 5 6 7 8 9; do
    grep -q "\"seed\":$s," "$O/$w.jsonl" 2>/dev/null && continue
    # exit 1: the plan failed validation, which is a result here
    out=$("$B" world "$w" --seed "$s" --attempts 1 --execute none --backend cpu --threads 1 \
      --json) || [ $? -eq 1 ]
    printf '%s\n' "$out" | jq -c --argjson s "$s" '{seed: $s, ok: .success, t: .planning_time_s,
        rr: .collisions.robot_robot, bs: .collisions.between_steps, rf: .repair_failing}' \
        >> "$O/$w.jsonl"
  done
done
