"""Load the outputs of `dmbd world WORLD --out DIR` in Python.

    python3 docs/snippets/load_outputs.py DIR [PNG]

Reads DIR/trajectories.csv with pandas and DIR/report.json with json, prints a summary
per robot (planned path length, final planned speed, goal reached; executed path length
when the plan was executed) and plots every robot's x-y path (planned solid, executed
dashed; start o, goal x) to PNG (default DIR/paths.png). The CSV's columns are documented in
src/report/csv.rs and in the README ("trajectories.csv").
"""

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402


def path_length(rows: pd.DataFrame) -> float:
    """Length of the polyline through the rows' (x_m, y_m), in metres."""
    return float(np.hypot(rows.x_m.diff(), rows.y_m.diff()).sum())


def main() -> None:
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "out")
    png = Path(sys.argv[2]) if len(sys.argv) > 2 else out / "paths.png"

    # empty fields (no speed / control there, or NaN) are the only missing values, and
    # robot names stay text even where one is called "NA"
    df = pd.read_csv(
        out / "trajectories.csv",
        dtype={"robot": str},
        keep_default_na=False,
        na_values=[""],
    )
    report = json.loads((out / "report.json").read_text())

    plan = df[df.source == "plan"]
    executed = df[df.source == "executed"]
    print(
        f"{report['world']}: {report['planner']}, seed {report['seed']}, "
        f"T = {report['horizon']}, dt = {report['dt']} s, "
        f"planning {report['planning_time_s']:.3f} s, "
        f"{'SUCCESS' if report['success'] else 'FAILED'}"
    )
    print(f"{'robot':<12} {'path m':>8} {'final v m/s':>12} {'goal':>6} {'executed m':>11}")
    for k, name in enumerate(report["robot_names"]):
        p = plan[plan.robot == name].sort_values("step")
        e = executed[executed.robot == name].sort_values("step")
        goal = {True: "yes", False: "no", None: "-"}[report["goal_reached"][k]]
        ex = f"{path_length(e):11.2f}" if len(e) else f"{'-':>11}"
        print(f"{name:<12} {path_length(p):8.2f} {p.v_mps.iloc[-1]:12.3f} {goal:>6} {ex}")

    fig, ax = plt.subplots(figsize=(7, 7))
    for name, robot in zip(report["robot_names"], report["scene"]["robots"]):
        p = plan[plan.robot == name].sort_values("step")
        (line,) = ax.plot(p.x_m, p.y_m, label=name)
        ax.plot(p.x_m.iloc[0], p.y_m.iloc[0], "o", color=line.get_color())  # start
        if robot["goal"] is not None:
            ax.plot(*robot["goal"][:2], "x", color=line.get_color())  # goal
        e = executed[executed.robot == name].sort_values("step")
        if len(e):
            ax.plot(e.x_m, e.y_m, "--", color=line.get_color(), alpha=0.7)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{report['world']}: planned (solid), executed (dashed), start o, goal x")
    if len(report["robot_names"]) <= 12:
        ax.legend(loc="best", fontsize="small")
    fig.savefig(png, dpi=100, bbox_inches="tight")
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
