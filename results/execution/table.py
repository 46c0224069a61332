"""results/execution.md from results/execution/runs.jsonl (see run.sh)."""
import json, math, subprocess, sys

runs = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
if subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "src", "Cargo.toml", "Cargo.lock"]).returncode:
    rev += " with uncommitted source changes"


def wilson(k, n, z=1.96):
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (100 * (c - h), 100 * (c + h))


print("# Plan, then execute in rapier2d: the verdict a user gets (issue 15)\n")
print("Written by `results/execution/run.sh` (then `python3 results/execution/table.py`) from")
print("`results/execution/runs.jsonl`: `dmbd world W --seed s --threads 2 --json` with a release")
print(f"build of commit `{rev}`, the shipped worlds and settings (`scale` profile, up to 3")
print("planning attempts; every attempt's plan is executed open loop in rapier2d and the attempt")
print("succeeds only when its plan check and its execution pass). **End to end** is the")
print("command's verdict (exit 0). Parking as shipped ends with both cars at rest (`arrive`:")
print("final speed ≤ 0.5 m/s, pursued by `Speed(weight: 10, last: 12)`); `parking --no-arrive` is")
print("the paper's task, bit-identical to the world before it had the option.")
print("**Physics contradicts** counts runs whose final plan passed")
print("the model check but whose execution failed: the verdict a user would have got from the")
print("model check alone. Seeds whose start is already in contact are left out. Planning times")
print("are not compared here (see `cpu_perf.md`).\n")
print("| world | seeds | end to end | 95 % CI | at the first attempt | plan check passed, physics contradicts | rapier contacts in successes | deepest contact in failures (m) | executed final speed of every robot (m/s): median / max |")
print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
worlds = []
for r in runs:
    if r["world"] not in worlds:
        worlds.append(r["world"])
for w in worlds:
    rs = [r for r in runs if r["world"] == w and not r["infeasible_start"]]
    ok = [r for r in rs if r["plan_success"] and r["execution_success"]]
    first = [r for r in ok if r["attempts"] == 1]
    contra = [r for r in rs if r["plan_success"] and not r["execution_success"]]
    lo, hi = wilson(len(ok), len(rs))
    depth = max([r["max_depth_m"] for r in rs if r not in ok], default=0.0)
    speeds = sorted(x for r in rs for x in (r.get("executed_final_speed") or []))
    speed = f"{speeds[len(speeds) // 2]:.2f} / {speeds[-1]:.2f}" if speeds else "—"
    name = w.replace(" --no-arrive", " `--no-arrive`")
    print(f"| {name} | {len(rs)} | {len(ok)}/{len(rs)} ({100 * len(ok) / len(rs):.0f} %) | {lo:.0f}–{hi:.0f} % "
          f"| {len(first)}/{len(rs)} | {len(contra)} | {sum(r['rapier_contacts'] for r in ok)} | {depth:.3f} | {speed} |")
print()
fails = [r for r in runs if not (r["plan_success"] and r["execution_success"]) and not r["infeasible_start"]]
if fails:
    print("Failures (after every attempt): " + "; ".join(
        f"{r['world']} seed {r['seed']} (plan {'passed' if r['plan_success'] else 'failed'}, execution "
        f"{'passed' if r['execution_success'] else 'failed'}, {r['rapier_contacts']} rapier contacts)"
        for r in fails) + ".\n")
print("Every success here is contact-free in rapier2d by construction of the verdict; the")
print("contradiction column says how often the model check alone would have been wrong about the")
print("final plan. The earlier version of this file (plans of the paper profile, `--swept`")
print("comparisons on rect_swap_8 and parking) is in the git history before issue 15's commits.")
