#!/usr/bin/env bash
# The per-build tables of results/cpu_perf.md: every CPU kernel build this machine has
# (`--simd`), the five timing worlds, seed 0, one attempt, no execution, CPU backend, both
# threads, median of RUNS runs (default 5), runs of the builds interleaved so that machine
# load hits them alike. Prints Markdown: the machine roofline (`dmbd roofline`), then per
# profile one table with planning time (median, min–max), counted GFLOP/s and the fraction
# of the measured peak of the build that ran (report.json → throughput).
#
#   cargo build --release && results/cpu_perf.sh [RUNS] > /tmp/cpu_perf_tables.md
set -euo pipefail
cd "$(dirname "$0")/.."
B=target/release/dmbd
RUNS=${1:-5}
WORLDS="parking rush_hour circ_swap_20 rect_swap_20 multi_floor"
BUILDS=$($B roofline --seconds 0.05 --bandwidth-mb 0 --json | jq -r '.peaks[].simd')
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT

echo "commit $(git rev-parse --short HEAD)$(git diff --quiet -- src || echo ' (with uncommitted changes)'), $(nproc) cores, $(rustc --version)"
echo
echo '```'
$B roofline
echo '```'
for profile in paper scale; do
  for w in $WORLDS; do
    for i in $(seq "$RUNS"); do
      for s in $BUILDS; do
        # --no-arrive: parking as the paper poses it (the other worlds have no `arrive`)
        $B world "$w" --seed 0 --attempts 1 --execute none --backend cpu --threads 2 \
          --simd "$s" --dmbd "(profile: $profile)" --no-arrive --json 2>/dev/null |
          jq -c '{t: .planning_time_s, g: .throughput.gflops, f: .throughput.fraction_of_machine_peak,
                  p: .throughput.machine_peak.gflops, ok: .success, steps: .denoising_steps}' \
          >> "$TMP/$profile.$w.$s" || true
      done
    done
  done
  echo
  echo "### \`$profile\` profile (\`--dmbd \"(profile: $profile)\"\`)"
  echo
  echo "| world | build | planning time, median (min–max) | denoising steps | GFLOP/s counted | % of the build's measured peak | vs the widest build |"
  echo "|---|---|---:|---:|---:|---:|---:|"
  for w in $WORLDS; do
    first=""
    for s in $BUILDS; do
      python3 - "$TMP/$profile.$w.$s" "$w" "$s" "${first:-}" <<'EOF'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
w, s, first = sys.argv[2], sys.argv[3], sys.argv[4]
t = [r["t"] for r in rows]
med = statistics.median(t)
g = statistics.median(r["g"] for r in rows)
f = statistics.median(r["f"] for r in rows)
steps = sorted({r["steps"] for r in rows})
ok = "" if all(r["ok"] for r in rows) else " ✗"
ratio = f"{med / float(first):.2f}×" if first else "1"
print(f"| {w}{ok} | {s} | {med:.2f} s ({min(t):.2f}–{max(t):.2f}) | {'/'.join(map(str, steps))} | {g:.1f} | {100 * f:.1f} % | {ratio} |")
open(sys.argv[1] + ".median", "w").write(str(med))
EOF
      [ -z "$first" ] && first=$(cat "$TMP/$profile.$w.$s.median")
    done
  done
done
echo
echo "✗: the seed-0 plan fails validation with one attempt (the shipped worlds allow 3)."
