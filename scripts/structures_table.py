#!/usr/bin/env python3
"""The README's table of the two structures of configuration control (Section II):
decentralized (a law per task, the default) and centralized (one law on Y = [X; Z]), on
every shipped scenario with an equality constraint, in all three modes.

    cargo build --release && python3 scripts/structures_table.py

For each run: the end-effector's error after the first second (max / RMS, from
trajectory.csv, the same for planar and spatial arms), the equality's error (max / RMS,
summary.json), misses, the outcome, and whether its rows are the in-process run's.
"""
import csv
import json
import math
import pathlib
import shutil
import subprocess
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
SUPERVISOR = ROOT / "target" / "release" / "supervisor"
SCENARIOS = ["wrap-oriented", "elbow", "panda-elbow"]
MODES = ["in-process", "lockstep", "realtime"]


def scenario_file(name, structure, tmp):
    """The shipped scenario, or a copy of it in `tmp` (its URDF beside it) with the
    centralized structure."""
    path = ROOT / "scenarios" / f"{name}.toml"
    if structure == "decentralized":
        return path
    text = path.read_text().replace(
        "[controller.end_effector]", '[controller]\nstructure = "centralized"\n\n[controller.end_effector]', 1)
    copy = tmp / f"{name}-centralized.toml"
    copy.write_text(text)
    if not (tmp / "arms").exists():
        shutil.copytree(ROOT / "scenarios" / "arms", tmp / "arms")
    return copy


def settled_error(out):
    """The end-effector's error after the first second: (max, RMS), m."""
    with open(out / "trajectory.csv") as f:
        rows = [r for r in csv.DictReader(f) if float(r["t"]) >= 1.0 and r["tracking"] == "1"]
    axes = [a for a in ("x", "y", "z") if a in rows[0]]
    e = [math.sqrt(sum((float(r[a]) - float(r[a + "_d"])) ** 2 for a in axes)) for r in rows]
    return max(e), math.sqrt(sum(v * v for v in e) / len(e))


def main():
    print("| scenario | structure | mode | end-effector after 1 s, max / RMS (mm) | equality, max / RMS "
          "| misses | outcome | rows |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as t:
        tmp = pathlib.Path(t)
        for name in SCENARIOS:
            for structure in ("decentralized", "centralized"):
                rows = {}
                for mode in MODES:
                    out = tmp / f"{name}-{structure}-{mode}"
                    subprocess.run([str(SUPERVISOR), "start", str(scenario_file(name, structure, tmp)), "--mode", mode,
                                    "--out", str(out)], capture_output=True, text=True)
                    s = json.loads((out / "summary.json").read_text())
                    rows[mode] = (out / "trajectory.csv").read_bytes()
                    same = "-" if mode == "in-process" else (
                        "= in-process" if rows[mode] == rows["in-process"] else "differ")
                    emax, erms = settled_error(out)
                    eq = "; ".join(f"{e['error_max'] * 1e3:.1f} / {e['error_rms'] * 1e3:.1f} m{e['unit']}"
                                   for e in s["equality_constraints"])
                    outcome = "completed" if s["completed"] else f"aborted at {s['abort_time_s']:.2f} s"
                    misses = s["deadline_misses"] if s["deadline_misses"] is not None else "-"
                    print(f"| {name} | {structure} | {mode} | {emax * 1e3:.1f} / {erms * 1e3:.1f} | {eq} | {misses} "
                          f"| {outcome} | {same} |", flush=True)


if __name__ == "__main__":
    main()
