#!/bin/bash
# Regenerates results/closed_loop.md: `dmbd replan` on rect_swap_4, 20 trials per case,
# with the shipped closed loop (a replan about every second, a 0.3 m clearance margin in
# the replans, the world's horizon_extension past T) and with the loop as it was before
# (`--every 10 --replan-margin 0 --extend-horizon 0`), on one build.
#
#   cargo build --release && results/closed_loop/run.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
B=${B:-target/release/dmbd}
D=results/closed_loop
NOISE=(--noise 0.3)
MISMATCH=(--mismatch '*:max_accel=0.7' --mismatch '*:wheelbase=1.3' --stop r0:5:3 --perturb 0.5)
BEFORE=(--every 10 --replan-margin 0 --extend-horizon 0)
section() { # title, directory, flags... (the world: $WORLD, default rect_swap_4)
  local title=$1 dir=$2 w=${WORLD:-rect_swap_4}
  shift 2
  $B replan "$w.ron" --trials 20 "$@" --out "$D/$dir" > /dev/null 2>&1
  {
    echo "## $title"
    echo
    echo '```sh'
    echo "dmbd replan $w.ron --trials 20 $* --out $D/$dir"
    echo '```'
    # the summary without its own title
    tail -n +2 "$D/$dir/summary.md"
  } >> "$TMP"
}
TMP=$(mktemp)
section "Actuation noise σ = 0.3, the shipped closed loop" rect_swap_4_noise "${NOISE[@]}"
section "Actuation noise σ = 0.3, the loop before (every 10 steps, no margin, no extension)" \
  rect_swap_4_noise_before "${NOISE[@]}" "${BEFORE[@]}"
section "Model mismatch, a stopping robot and perturbed starts, the shipped closed loop" \
  rect_swap_4_mismatch "${MISMATCH[@]}"
section "Model mismatch, a stopping robot and perturbed starts, the loop before" \
  rect_swap_4_mismatch_before "${MISMATCH[@]}" "${BEFORE[@]}"
section "Actuation noise σ = 0.3 with swept collision checks in every plan (--swept 4)" \
  rect_swap_4_noise_swept4 "${NOISE[@]}" --swept 4
# a moving obstacle that does not do what it announced
WORLD=crosswalk section "Crosswalk: the pedestrian stops in the robots' way at 3.5 s" \
  crosswalk_stop --obstacle-stop pedestrian:3.5
WORLD=crosswalk section "Crosswalk: the pedestrian turns south at 3 s" \
  crosswalk_turn --obstacle-path 'pedestrian:0,-12,2;3,-6,2;6,-6,-4'
{
  cat <<HEAD
# Closed-loop replanning under disturbances

Written by \`results/closed_loop/run.sh\` (release build of commit \`$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- src Cargo.toml Cargo.lock || echo ' with uncommitted source changes')\`,
\`$B\`, 2 threads, this 2-core machine; other jobs may have shared the cores, so the
latencies are upper bounds). Every trial plans rect_swap_4 with DMBD (the shipped \`scale\`
profile, seed s), then executes that plan in rapier2d twice under the same disturbance
realisation: open loop (the planned controls) and closed loop (receding-horizon DMBD from
the measured state; README *Execution in rapier2d*). The shipped closed loop replans
about every second (round(1 s / dt) = 4 control steps here) with a 10-step schedule,
plans its replans with a 0.3 m clearance margin (room for the tracking error between two
replans; the first plan and every check are unchanged), and may run up to the world's
\`horizon_extension\` (103 steps) past T while a robot is off its goal, the replans then
keeping at least two periods ahead; reaching the goals ends the run. "The loop before" is
the same build with \`--every 10 --replan-margin 0 --extend-horizon 0\`: the closed loop
as it was until this change (horizon pinned to T). Success: no rapier contact, every
goal reached at the end. The model check is the first plan's.

The last two sections plan \`crosswalk\` (circ_swap_4 with a pedestrian, a moving
obstacle announced to cross at 2 m/s) and execute it while the pedestrian does something
else: the plan avoids the announced path, the open loop follows it blindly, and the closed
loop (every 10 steps here, dt = 0.1 s) replans as soon as the pedestrian is 0.1 m off the
broadcast's forecast, against a constant-velocity prediction from what it observed, with
3× the replanning schedule from then on (README *Moving obstacles*).

HEAD
  cat "$TMP"
  cat <<'TAIL'
Each directory has `trials.jsonl` (one line per trial: the model verdict, the open- and
closed-loop verdicts, contacts, goals reached, the largest goal distance and deviation,
cycle latencies, the steps run past T and why the run ended), `summary.md`,
`trial0_open_loop.svg` and `trial0_closed_loop.svg` (executed paths over the plan in grey,
red rings at rapier contacts). The command also writes `trial0/index.html` (the viewer with
every replanning cycle's plan) and its `report.json`; they are generated pages, so they are
not committed.
TAIL
} > results/closed_loop.md
rm -f "$TMP"
