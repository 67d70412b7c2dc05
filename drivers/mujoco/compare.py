#!/usr/bin/env python3
"""MuJoCo as the plant beside the Rust plant, over every shipped scenario that completes:
the README's table "MuJoCo as the arm" and its picture.

    cargo build --release && python3 drivers/mujoco/compare.py [--out DIR] [--python PY]

For each shipped scenario (`supervisor list`) the Rust plant runs it in-process first;
one that does not complete there (closing-disks aborts by design; outside-obstacles waits
for a publisher) is listed as skipped. Each one that does is run with the MuJoCo driver
as its plant (`--driver external`) in lockstep and in realtime, and in lockstep again
with avoidance off. For each run: the outcome, the tracking error (a spatial arm's after
its first second), the supervisor's min clearance beside MuJoCo's smallest distance, the
contacts and deepest penetration MuJoCo found, and the largest joint-angle difference of
any row from the Rust plant's in-process run. Writes DIR/comparison.md (the table),
DIR/comparison.json (every figure) and DIR/mujoco-vs-rust.svg (that difference over time).

PY is an interpreter with the packages of drivers/python/requirements.txt and
drivers/mujoco/requirements.txt; by default the venv the tests build (target/py-venv),
else python3.
"""

import argparse
import csv
import json
import math
import pathlib
import secrets
import shutil
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent.parent
SUPERVISOR = ROOT / "target" / "release" / "supervisor"
DRIVER = ROOT / "drivers" / "mujoco" / "mujoco_driver.py"


def shipped():
    """The shipped scenarios' names, as `supervisor list` gives them."""
    out = subprocess.run([str(SUPERVISOR), "list"], capture_output=True, text=True, check=True).stdout
    return [line.split()[0] for line in out.splitlines() if line.strip()]


def scenario_file(name, tmp, avoidance=True):
    """The scenario's file: the shipped one, or a copy with avoidance off in `tmp` (its
    URDF beside it)."""
    path = ROOT / "scenarios" / f"{name}.toml"
    if avoidance:
        return path
    text = path.read_text()
    if "[avoidance]\n" in text:
        text = text.replace("[avoidance]\n", "[avoidance]\nenabled = false\n", 1)
    else:
        text += "\n[avoidance]\nenabled = false\n"
    copy = tmp / f"{name.replace('/', '-')}-unavoided.toml"
    copy.write_text(text)
    if (ROOT / "scenarios" / "arms").is_dir() and not (tmp / "arms").exists():
        shutil.copytree(ROOT / "scenarios" / "arms", tmp / "arms")
    return copy


def summary(out):
    path = out / "summary.json"
    return json.loads(path.read_text()) if path.exists() else None


def rust_run(name, out):
    """The Rust plant's in-process run: its summary, or None and what the supervisor said."""
    p = subprocess.run([str(SUPERVISOR), "start", name, "--mode", "in-process", "--out", str(out)],
                       capture_output=True, text=True)
    return summary(out), (p.stderr.strip().splitlines() or [""])[-1]


def mujoco_run(python, scenario, mode, out, run_id):
    """The scenario with the MuJoCo driver as its plant: (summary, MuJoCo's report)."""
    driver = subprocess.Popen([python, str(DRIVER), "--scenario", str(scenario), "--run", run_id,
                               "--mode", mode, "--out", str(out)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    sup = subprocess.run([str(SUPERVISOR), "start", str(scenario), "--driver", "external", "--run", run_id,
                          "--mode", mode, "--out", str(out)], capture_output=True, text=True)
    try:
        driver.wait(timeout=30)
    except subprocess.TimeoutExpired:
        driver.kill()
        driver.wait()
    report = out / "mujoco.json"
    if not report.exists():
        sys.exit(f"{scenario} ({mode}): no mujoco.json; supervisor: {sup.stderr}\ndriver: {driver.stderr.read()}")
    return summary(out), json.loads(report.read_text())


def joint_angles(out):
    with open(out / "trajectory.csv") as f:
        rows = list(csv.DictReader(f))
    names = [k for k in rows[0] if k.startswith("theta_") and not k.startswith("theta_dot")]
    return [(float(r["t"]), [float(r[k]) for k in names]) for r in rows]


def difference(a, b):
    """Per row (by cycle), the largest |theta_a - theta_b| of any joint: [(t, rad)]."""
    return [(ta, max(abs(x - y) for x, y in zip(qa, qb))) for (ta, qa), (_, qb) in zip(a, b)]


def tracking(s):
    """The tracking error the README quotes: a spatial arm's after its first second."""
    return s.get("tracking_error_max_after_1s_m", s["tracking_error_max_m"])


def outcome(s):
    if s is None:
        return "no summary"
    if s["completed"]:
        return "completed"
    return f"aborted at {s['abort_time_s']:.3f} s: {s['abort_reason']}"


def mm(v):
    return "n/a" if v is None else f"{v * 1e3:.3f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "target" / "mujoco-comparison"))
    venv = ROOT / "target" / "py-venv" / "bin" / "python"
    ap.add_argument("--python", default=str(venv) if venv.exists() else "python3")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="mujoco-compare-"))
    figures, skipped, series = [], [], {}
    for name in shipped():
        base = out / name.replace("/", "-")
        rust, said = rust_run(name, base / "rust")
        if rust is None or not rust["completed"]:
            skipped.append((name, outcome(rust) if rust else said))
            continue
        rust_q = joint_angles(base / "rust")
        for mode, avoidance in [("lockstep", True), ("realtime", True), ("lockstep", False)]:
            tag = mode if avoidance else "lockstep-unavoided"
            run_id = secrets.token_hex(6)
            s, m = mujoco_run(args.python, scenario_file(name, tmp, avoidance), mode, base / tag, run_id)
            diff = difference(joint_angles(base / tag), rust_q) if avoidance else []
            if avoidance:
                series[(name, mode)] = diff
            row = {
                "scenario": name, "mode": mode, "avoidance": avoidance, "outcome": outcome(s),
                "tracking_error_m": tracking(s) if s else None,
                "min_clearance_m": s.get("min_clearance_m") if s else None,
                "mujoco_min_distance_m": m["min_distance_m"],
                "contacts": m["contacts"], "contact_cycles": m["contact_cycles"],
                "deepest_penetration_m": m["deepest_penetration_m"],
                "cycles_measured": m["cycles_measured"], "cycles_unmeasured": m["cycles_unmeasured"],
                "max_joint_difference_rad": max((d for _, d in diff), default=None),
                "deadline_misses": s.get("deadline_misses") if s else None,
                "rtt_p99_us": ((s.get("latency_us") or {}).get("rtt") or {}).get("p99") if s else None,
            }
            figures.append(row)
            print(json.dumps(row), flush=True)
    (out / "comparison.json").write_text(json.dumps({"runs": figures, "skipped": skipped}, indent=1) + "\n")
    table = markdown(figures, skipped)
    (out / "comparison.md").write_text(table)
    picture(series, out / "mujoco-vs-rust.svg")
    print(table)
    print(f"-> {out}/comparison.md, comparison.json, mujoco-vs-rust.svg")
    shutil.rmtree(tmp, ignore_errors=True)


def markdown(figures, skipped):
    lines = [
        "| scenario | mode | avoidance | outcome | tracking error (mm) | min clearance, supervisor (mm) "
        "| min distance, MuJoCo (mm) | MuJoCo contacts (cycles) | deepest penetration (mm) "
        "| max joint-angle difference from the Rust plant (rad) | misses |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in figures:
        d = r["max_joint_difference_rad"]
        lines.append(
            f"| {r['scenario']} | {r['mode']} | {'on' if r['avoidance'] else 'off'} | {r['outcome']} "
            f"| {mm(r['tracking_error_m'])} | {mm(r['min_clearance_m'])} | {mm(r['mujoco_min_distance_m'])} "
            f"| {r['contacts']} ({r['contact_cycles']}) | {mm(r['deepest_penetration_m'])} "
            f"| {'-' if d is None else f'{d:.1e}'} | {r['deadline_misses']} |")
    for name, why in skipped:
        lines.append(f"| {name} | | | skipped, in-process with the Rust plant: {why} | | | | | | | |")
    return "\n".join(lines) + "\n"


def picture(series, path):
    """|theta_MuJoCo - theta_Rust| over time, log scale: one panel per mode, one line per
    scenario. Plain SVG, no plotting package."""
    modes = ["lockstep", "realtime"]
    names = sorted({n for n, _ in series})
    width, panel_h, left, top, right = 960, 300, 70, 30, 250
    height = panel_h * len(modes) + 40
    t_end = max((s[-1][0] for s in series.values() if s), default=1.0)
    lo, hi = -17, 0  # decades of rad
    colours = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
               "#17becf", "#ff7f0e", "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173"]
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/>']
    for p, mode in enumerate(modes):
        y0 = top + p * panel_h
        w, h = width - left - right, panel_h - 70
        x = lambda t: left + w * t / t_end  # noqa: E731
        y = lambda v: y0 + h * (hi - max(lo, min(hi, math.log10(max(v, 1e-300))))) / (hi - lo)  # noqa: E731
        out.append(f'<text x="{left}" y="{y0 - 8}" font-size="14">MuJoCo driver, {mode}, against the Rust plant '
                   f'in-process: largest |theta difference| of any joint, rad (both RK4; 0 drawn at 1e-17)</text>')
        out.append(f'<rect x="{left}" y="{y0}" width="{w}" height="{h}" fill="none" stroke="black"/>')
        for dec in range(lo, hi + 1, 2):
            out.append(f'<line x1="{left}" x2="{left + w}" y1="{y(10.0 ** dec):.1f}" y2="{y(10.0 ** dec):.1f}" '
                       f'stroke="#ddd"/><text x="{left - 6}" y="{y(10.0 ** dec) + 4:.1f}" '
                       f'text-anchor="end">1e{dec}</text>')
        for s in range(0, int(t_end) + 1, 2):
            out.append(f'<text x="{x(s):.1f}" y="{y0 + h + 16}" text-anchor="middle">{s}</text>')
        out.append(f'<text x="{left + w / 2}" y="{y0 + h + 32}" text-anchor="middle">t (s)</text>')
        for i, name in enumerate(names):
            pts = series.get((name, mode), [])
            step = max(1, len(pts) // 600)
            # The largest difference in each drawn interval, so no spike is lost.
            drawn = [(pts[j][0], max(d for _, d in pts[j:j + step])) for j in range(0, len(pts), step)]
            path_d = " ".join(f"{'M' if j == 0 else 'L'}{x(t):.1f},{y(v):.1f}" for j, (t, v) in enumerate(drawn))
            colour = colours[i % len(colours)]
            out.append(f'<path d="{path_d}" fill="none" stroke="{colour}" stroke-width="1.2"/>')
            ly = y0 + 14 + i * 15
            out.append(f'<line x1="{left + w + 12}" x2="{left + w + 32}" y1="{ly - 4}" y2="{ly - 4}" '
                       f'stroke="{colour}" stroke-width="2"/><text x="{left + w + 36}" y="{ly}">{name}</text>')
    out.append("</svg>")
    path.write_text("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
