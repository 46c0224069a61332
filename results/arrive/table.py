"""results/arrive.md from results/arrive/runs.jsonl (see run.sh)."""
import json, math, statistics, subprocess, sys

runs = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
if subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "src", "Cargo.toml", "Cargo.lock"]).returncode:
    rev += " with uncommitted source changes"


def wilson(k, n, z=1.96):
    if n == 0:
        return (0.0, 0.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (100 * (c - h), 100 * (c + h))


print("# Arrive and stop: parking with and without `arrive` (issue 15)\n")
print("Written by `results/arrive/run.sh` (then `python3 results/arrive/table.py`) from")
print("`results/arrive/runs.jsonl`: `dmbd world parking --seed s --threads 2 [--no-arrive] --json`")
print(f"with a release build of commit `{rev}` (the shipped settings: `scale` profile, 3 planning")
print("attempts, open-loop execution in rapier2d; an attempt succeeds only when its plan check and")
print("its execution pass). `arrive` is the shipped world: both cars must end at ≤ 0.5 m/s, pursued")
print("by `Speed(weight: 10, last: 12)`; `--no-arrive` is the paper's task (bit-identical to the")
print("world before it had the option). End to end = the command's verdict (exit 0). Seeds whose")
print("start is already in contact are left out.\n")
print("| world | seeds | end to end | 95 % CI | end to end at the first attempt | median attempts | executed final speed of every robot (m/s): median / max | rapier contacts in successes |")
print("|---|---:|---:|---:|---:|---:|---:|---:|")
for v in ["arrive", "no-arrive"]:
    rs = [r for r in runs if r["variant"] == v and not r["infeasible_start"]]
    if not rs:
        continue
    ok = [r for r in rs if r["plan_success"] and r["execution_success"]]
    first = [r for r in ok if r["attempts"] == 1]
    lo, hi = wilson(len(ok), len(rs))
    speeds = [x for r in rs for x in (r["executed_final_speed"] or [])]
    contacts = sum(r["rapier_contacts"] for r in ok)
    print(f"| parking{'' if v == 'arrive' else ' `--no-arrive`'} | {len(rs)} | {len(ok)}/{len(rs)} ({100 * len(ok) / len(rs):.0f} %) | {lo:.0f}–{hi:.0f} % | {len(first)}/{len(rs)} | {statistics.median(r['attempts'] for r in rs):.0f} | {statistics.median(speeds):.2f} / {max(speeds):.2f} | {contacts} |")
print()
fails = [r for r in runs if not (r["plan_success"] and r["execution_success"]) and not r["infeasible_start"]]
if fails:
    print("Failures: " + "; ".join(
        f"{r['variant']} seed {r['seed']} (plan {'passed' if r['plan_success'] else 'failed'}, execution "
        f"{'passed' if r['execution_success'] else 'failed'}, final speeds {[round(x, 2) for x in r['executed_final_speed'] or []]} m/s)"
        for r in fails) + ".\n")
print("Planning times are not compared here (the runs shared the machine with builds); see")
print("`cpu_perf.md` and README *Timings*.")
