#!/usr/bin/env bash
# Regenerates every trial behind results/scale.md (resumable: rerun to finish a cut run).
# One planning attempt everywhere (the paper's planner is one-shot); trial s uses seed s.
# Usage: results/scale/run.sh [stage ...]   stages: current ablation_dwf_itw ablation_current candidates
# candidates_both candidates_temperature candidates_relax candidates_in_the_way
# candidates_deepen_failing candidates_in_contact candidates_multipliers candidates_persist candidates_restart candidates_restart_swaps small_dwf_itw large_dwf_itw sweep_dwf_itw sweep_paper yield30 acceptance large ablation followup sweep
# (default all).
# `current` is the acceptance worlds under the current default (since ef34ba7: repair with
# `deepen: 2, deepen_while_failing: true, relax: 3.0, relax_in_the_way: true`) and
# `ablation_dwf_itw` its ablation; `ablation_current` and the candidates vary the default before it (since 9cb8f5a:
# `repair.deepen: 2`); `yield30` those of the default of 6275bc9 (repair 30 rounds,
# `yield_by_index`, no deepening); the
# other stages' trials are of the default before 6275bc9 (repair 10 rounds, no
# yield_by_index) and its ablation. Stages of an earlier default resume their folders only with that default's
# binary: with today's they would run today's profile.
set -euo pipefail
cd "$(dirname "$0")/../.."
B=${B:-target/release/dmbd}
O=results/scale
run() { "$B" bench "$@" --planners dmbd --attempts 1; }
# the shipped worlds' own attempts (3: random restarts after a failed validation)
shipped() { "$B" bench "$@" --planners dmbd; }

# the configurations of the ablation (seeds 0-4): the paper profile, the scale profile
# without one of its levers, and the scale profile with one of the levers it leaves out
ABLATION=(
  "(profile: paper)"
  "(temperature: Fixed)"
  "(repair: (rounds: 0, steps: 0))"
  "(contact: (depth: false))"
  "(clip: 1.0)"
  "(collision_ramp: (1.0, 10.0))"
  "(colours: 2)"
  "(multipliers: (every: 10, growth: 1.5))"
)

# the ablation of the current default (seeds 0-4): the paper profile, the default without
# one of its levers, and with one of the levers it leaves out
ABLATION_CURRENT=(
  "(profile: paper)"
  "(temperature: Fixed)"
  "(repair: (rounds: 0, steps: 0))"
  "(repair: (rounds: 30, steps: 30, growth: 3.0, yield_by_index: true))"
  "(repair: (rounds: 30, steps: 30, growth: 3.0, deepen: 2))"
  "(contact: (depth: false))"
  "(clip: 1.0)"
  "(collision_ramp: (1.0, 10.0))"
  "(colours: 2)"
  "(multipliers: (every: 10, growth: 1.5))"
)

# `swaps_into PREFIX [FLAG...]`: circ/rect swap 8 and 20 and multi_floor 10, every seed, into
# folders PREFIXcirc_swap, PREFIXrect_swap, PREFIXmulti_floor
swaps_into() {
  local P=$1
  shift
  run circ_swap --n 8,20 --trials 20 "$@" --out "${P}circ_swap"
  run rect_swap --n 8,20 --trials 20 "$@" --out "${P}rect_swap"
  run multi_floor --n 10 --trials 20 "$@" --out "${P}multi_floor"
}

# the acceptance worlds, every seed, into folder $1
accept_into() {
  local D=$1
  swaps_into "$D/"
  run rush_hour --trials 50 --out $D/rush_hour
  run parking --trials 50 --out $D/parking
  shipped rush_hour --trials 50 --out $D/rush_hour_attempts
  shipped parking --trials 50 --out $D/parking_attempts
}

# the default before 6275bc9 (its trials are recorded: with today's binary this resumes)
acceptance() { accept_into $O; }

# the current default (since ef34ba7: repair with `deepen: 2, deepen_while_failing: true,
# relax: 3.0, relax_in_the_way: true`), and parking as the paper's task (the shipped world
# asks both cars to end at rest; the paper's does not). default_deepen2/ holds the same
# runs of the default before ef34ba7 (`deepen: 2` alone): this stage wrote them with that
# binary.
current() {
  accept_into $O/default_dwf_itw
  run parking --trials 50 --no-arrive --out $O/default_dwf_itw/parking_no_arrive
}

# the default of 6275bc9 (no deepening), and the default's repair before it (10 rounds, no
# yield_by_index) on parking and rush hour with the same binary: the like-for-like comparison
yield30() {
  accept_into $O/default_yield30
  local old="(repair: (rounds: 10, steps: 30, growth: 3.0, swept: 3))"
  run parking --trials 50 --dmbd "$old" --out $O/default_yield30/parking
  run rush_hour --trials 50 --dmbd "$old" --out $O/default_yield30/rush_hour
}

ablation() {
  for d in "${ABLATION[@]}"; do
    run circ_swap --n 8,20 --trials 5 --dmbd "$d" --out $O/circ_swap
    run rect_swap --n 8,20 --trials 5 --dmbd "$d" --out $O/rect_swap
    run multi_floor --n 10 --trials 5 --dmbd "$d" --out $O/multi_floor
    run parking --trials 5 --dmbd "$d" --out $O/parking
    run rush_hour --trials 5 --dmbd "$d" --out $O/rush_hour
  done
}

# the ablation of the current default, its own row included
ablation_current() {
  local D=$O/ablation_deepen2
  # the default itself first (no flag), so that every row runs with the same binary and load
  for d in "" "${ABLATION_CURRENT[@]}"; do
    local f=()
    [ -n "$d" ] && f=(--dmbd "$d")
    run circ_swap --n 8,20 --trials 5 "${f[@]}" --out $D/circ_swap
    run rect_swap --n 8,20 --trials 5 "${f[@]}" --out $D/rect_swap
    run multi_floor --n 10 --trials 5 "${f[@]}" --out $D/multi_floor
    run parking --trials 5 "${f[@]}" --out $D/parking
    run rush_hour --trials 5 "${f[@]}" --out $D/rush_hour
  done
}

# the ablation of the default since ef34ba7 (seeds 0-4): the default itself, the paper
# profile, the default without one of its levers, and (last, without N = 50) with one of
# the levers it leaves out
D_REPAIR="rounds: 30, steps: 30, growth: 3.0"
ABLATION_DWF_ITW=(
  "(profile: paper)"
  "(repair: (rounds: 0, steps: 0))"
  "(temperature: Fixed)"
  "(repair: ($D_REPAIR, yield_by_index: true, deepen: 2, relax: 3.0, relax_in_the_way: true))"
  "(repair: ($D_REPAIR, yield_by_index: true, deepen: 2, deepen_while_failing: true))"
  "(repair: ($D_REPAIR, yield_by_index: true, relax: 3.0, relax_in_the_way: true))"
  "(repair: ($D_REPAIR, deepen: 2, deepen_while_failing: true, relax: 3.0, relax_in_the_way: true))"
  "(contact: (depth: false))"
)
ABLATION_DWF_ITW_ADD=(
  "(clip: 1.0)"
  "(collision_ramp: (1.0, 10.0))"
  "(colours: 2)"
  "(multipliers: (every: 10, growth: 1.5))"
)
ablation_dwf_itw() {
  local D=$O/ablation_dwf_itw
  ablation_row() { # N of the swaps, then the flag ("" for the default)
    local ns=$1 f=()
    [ -n "$2" ] && f=(--dmbd "$2")
    run circ_swap --n "$ns" --trials 5 "${f[@]}" --out $D/circ_swap
    run rect_swap --n "$ns" --trials 5 "${f[@]}" --out $D/rect_swap
    run multi_floor --n 10 --trials 5 "${f[@]}" --out $D/multi_floor
    run parking --trials 5 "${f[@]}" --out $D/parking
    run rush_hour --trials 5 "${f[@]}" --out $D/rush_hour
  }
  for d in "" "${ABLATION_DWF_ITW[@]}"; do ablation_row 8,20,50 "$d"; done
  for d in "${ABLATION_DWF_ITW_ADD[@]}"; do ablation_row 8,20 "$d"; done
}

# The candidates for the next default on the two worlds short of the one-shot target.
# `candidate FLAG PREFIX WORLD...`: each world (parking, rush hour) with every seed, under
# the default with FLAG, into $CAND/PREFIXWORLD (candidates_deepen2: the default before
# ef34ba7's candidates; candidates_dwf_itw: the current default's)
CAND=candidates_deepen2
candidate() {
  local flag=$1 prefix=$2
  shift 2
  for w in "$@"; do run "$w" --trials 50 --dmbd "$flag" --out "$O/$CAND/$prefix$w"; done
}

# `candidate_swaps FLAG PREFIX`: the other acceptance worlds under the default with FLAG
candidate_swaps() { swaps_into "$O/candidates_deepen2/$2" --dmbd "$1"; }

# the current default's repair, the base of every candidate below
REPAIR="rounds: 30, steps: 30, growth: 3.0, yield_by_index: true, deepen: 2"

# in the ablation of the current default: the paper's fixed temperature, and the repair sweeping at
# the success check's resolution (both into the worlds' own folder names)
candidates() {
  candidate "(temperature: Fixed)" "" rush_hour parking
  candidate "(repair: ($REPAIR, sweep_as_check: true))" "" rush_hour parking
}

# both candidates together (their own folders, so that this stage can run beside the one above)
candidates_both() {
  candidate "(temperature: Fixed, repair: ($REPAIR, sweep_as_check: true))" both_ rush_hour parking
}

# the weighting rule by phase and a sharper target: the adapted temperature in the main phase
# and the paper's fixed one in the repair rounds, the reverse, and a target ESS of 2
candidates_temperature() {
  candidate "(repair: ($REPAIR, temperature: Fixed))" repair_fixed_ rush_hour
  candidate "(temperature: Fixed, repair: ($REPAIR, temperature: TargetEss(ess: 5.0, floor: true)))" \
    main_fixed_ parking rush_hour
  candidate "(temperature: TargetEss(ess: 2.0, floor: true))" ess2_ rush_hour parking
}

# a robot that misses its goal without touching a robot relaxes its collision weights
# (`repair.relax`), on every acceptance world; then with the sharper ESS target
candidates_relax() {
  local r="(repair: ($REPAIR, relax: 3.0))"
  local e="(temperature: TargetEss(ess: 2.0, floor: true), repair: ($REPAIR, relax: 3.0))"
  candidate "$r" relax_ parking rush_hour
  candidate_swaps "$r" relax_
  candidate "$e" ess2_relax_ rush_hour parking
  candidate_swaps "$e" ess2_relax_
}

# `cl_cbs FLAG FOLDER`: the CL-CBS development sample under the default with FLAG, with the
# shipped attempts (as in results/cl_cbs), into results/cl_cbs/FOLDER
cl_cbs() { "$B" bench ../shared/benchmarks/cl_cbs --dmbd "$1" --out "results/cl_cbs/$2"; }

# the relax only of the robots in the way (`repair.relax_in_the_way`): the CL-CBS sample
# first (where relaxing every robot lost two instances; the shipped attempts, as in
# results/cl_cbs), then the acceptance worlds; then the sharper ESS target
candidates_in_the_way() {
  local r="(repair: ($REPAIR, relax: 3.0, relax_in_the_way: true))"
  cl_cbs "$r" relax_in_the_way
  candidate "$r" itw_ parking rush_hour
  candidate_swaps "$r" itw_
  # the sharper ESS target on the CL-CBS sample, with the targeted relax and alone (it
  # loses instances there, so it went no further)
  local e="(temperature: TargetEss(ess: 2.0, floor: true), repair: ($REPAIR, relax: 3.0, relax_in_the_way: true))"
  cl_cbs "$e" ess2_relax_in_the_way
  cl_cbs "(temperature: TargetEss(ess: 2.0, floor: true))" ess2
}

# deepening counted over the checks a robot fails, not only the rounds it repairs
# (`repair.deepen_while_failing`): the CL-CBS sample first, then the acceptance worlds
candidates_deepen_failing() {
  local r="(repair: ($REPAIR, deepen_while_failing: true))"
  cl_cbs "$r" deepen_while_failing
  candidate "$r" dwf_ rush_hour parking
  candidate_swaps "$r" dwf_
  # with the targeted relax
  local b="(repair: ($REPAIR, deepen_while_failing: true, relax: 3.0, relax_in_the_way: true))"
  cl_cbs "$b" deepen_while_failing_itw
  candidate "$b" dwf_itw_ rush_hour parking
  candidate_swaps "$b" dwf_itw_
}

# the default (since ef34ba7) with a blocked robot relaxing its weights of the robots in
# its way also while it touches them (`repair.relax_in_contact`): parking and rush hour
# (it lost rush hour seeds, so it went no further)
candidates_in_contact() {
  local r="(repair: ($REPAIR, deepen_while_failing: true, relax: 3.0, relax_in_the_way: true, relax_in_contact: true))"
  candidate "$r" ric_ rush_hour parking
}

# the 50-robot swaps under the default of the fifth session of 2026-12-24 (deepening by
# failed checks with the targeted relax)
large_dwf_itw() {
  run circ_swap --n 50 --trials 10 --out $O/default_dwf_itw/large
  run rect_swap --n 50 --trials 10 --out $O/default_dwf_itw/large
}

# contact multipliers in the reverse process (every 5 steps, growth 2) on top of the
# current default (since ef34ba7), into candidates_dwf_itw/: rush hour, then parking (the
# worlds most sensitive to a change of the collision weights; parking was stopped after 5
# seeds, scale.md says why)
candidates_multipliers() {
  CAND=candidates_dwf_itw candidate "(multipliers: (every: 5, growth: 2.0))" mult5_2.0_ rush_hour parking
}

# the same multipliers raised only for a contact two checks in a row saw
# (`multipliers.persist`, since the eighth session)
candidates_persist() {
  CAND=candidates_dwf_itw candidate "(multipliers: (every: 5, growth: 2.0, persist: 2))" mult5_2.0_p2_ rush_hour parking
}

# a stalled team re-plans together: the current default with `repair.restart_stalled: 5`
# (since the eighth session), every seed of parking and rush hour, then the other worlds
RS5="(repair: ($REPAIR, deepen_while_failing: true, relax: 3.0, relax_in_the_way: true, restart_stalled: 5))"
candidates_restart() {
  CAND=candidates_dwf_itw candidate "$RS5" rs5_ rush_hour parking
}
candidates_restart_swaps() {
  cl_cbs "$RS5" restart_stalled5
  swaps_into "$O/candidates_dwf_itw/rs5_" --dmbd "$RS5"
  run circ_swap --n 50 --trials 10 --dmbd "$RS5" --out $O/candidates_dwf_itw/rs5_large
  run rect_swap --n 50 --trials 10 --dmbd "$RS5" --out $O/candidates_dwf_itw/rs5_large
}

# the small teams under the current default on the grid of the results/ tables the issue
# measured against (N = 2-10, seeds 0-9, one attempt): results/{circ_swap,rect_swap,multi_floor}
small_dwf_itw() {
  for f in circ_swap rect_swap multi_floor; do
    run $f --n 2,4,6,8,10 --trials 10 --out $O/default_dwf_itw/small_$f
  done
}

# success and time against N under the current default, for the plots: N = 2, 4, 10, 14
# (5 seeds; 8 and 20 come from `current`, 50 from `large_dwf_itw`) and the 100-robot circle
# swap (5 seeds, about 13 min each on this 2-core machine)
sweep_dwf_itw() {
  for f in circ_swap rect_swap; do
    run $f --n 2,4,10,14 --trials 5 --out $O/default_dwf_itw/sweep_$f
  done
  run circ_swap --n 100 --trials 5 --out $O/default_dwf_itw/large
}

# the paper profile's series of the same plots, by the same build on the same machine
sweep_paper() {
  local p="(profile: paper)"
  for f in circ_swap rect_swap; do
    run $f --n 2,4,10,14 --trials 5 --dmbd "$p" --out $O/default_dwf_itw/sweep_$f
    run $f --n 8,20 --trials 5 --dmbd "$p" --out $O/default_dwf_itw/$f
    run $f --n 50 --trials 5 --dmbd "$p" --out $O/default_dwf_itw/large
  done
  run circ_swap --n 100 --trials 3 --dmbd "$p" --out $O/default_dwf_itw/large
}

large() {
  run circ_swap --n 50 --trials 10 --out $O/large
  run rect_swap --n 50 --trials 10 --out $O/large
  run circ_swap --n 100 --trials 5 --out $O/large
  run circ_swap --n 50 --trials 5 --dmbd "(profile: paper)" --out $O/large
  run rect_swap --n 50 --trials 5 --dmbd "(profile: paper)" --out $O/large
  run circ_swap --n 100 --trials 3 --dmbd "(profile: paper)" --out $O/large
}

# the one lever whose removal did not cost a seed in the ablation (the paper's fixed
# temperature, with early exit: faster): the acceptance worlds with every seed
followup() {
  d="(temperature: Fixed)"
  run circ_swap --n 20 --trials 20 --dmbd "$d" --out $O/circ_swap
  run rect_swap --n 20 --trials 20 --dmbd "$d" --out $O/rect_swap
  run multi_floor --n 10 --trials 20 --dmbd "$d" --out $O/multi_floor
  run parking --trials 50 --dmbd "$d" --out $O/parking
  run rush_hour --trials 50 --dmbd "$d" --out $O/rush_hour
}

# success and time against N: N = 2, 4, 10, 14 here, 8 and 20 from the acceptance and
# ablation folders, 50 and 100 from large
sweep() {
  for f in circ_swap rect_swap; do
    run $f --n 2,4,10,14 --trials 5 --out $O/sweep_$f
    run $f --n 2,4,10,14 --trials 5 --dmbd "(profile: paper)" --out $O/sweep_$f
  done
}

stages=("$@")
[ ${#stages[@]} -eq 0 ] && stages=(current ablation_dwf_itw ablation_current candidates candidates_both candidates_temperature candidates_relax candidates_in_the_way candidates_deepen_failing candidates_in_contact candidates_multipliers candidates_persist candidates_restart candidates_restart_swaps small_dwf_itw large_dwf_itw sweep_dwf_itw sweep_paper yield30 acceptance large ablation followup sweep)
for s in "${stages[@]}"; do "$s"; done
