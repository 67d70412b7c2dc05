#!/usr/bin/env python3
"""Runs the four planar scenarios, shipped and paper-exact, the three with equality
constraints and joint limits, and the four spatial ones in-process, and prints the
README's results table from their summary.json files; then runs the spatial ones and the
constraint ones in all three modes and prints the tables of "Spatial arms" and of
"Equality constraints and joint limits".

    cargo build --release && python3 scripts/results_table.py
"""
import json
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
SUPERVISOR = ROOT / "target" / "release" / "supervisor"
SCENARIOS = ["wrap", "two-obstacles", "moving-obstacle", "rectangle"]
SPATIAL = ["panda-wrap", "panda-sweep", "panda-gap", "panda-block"]
CONSTRAINED = ["wrap-oriented", "elbow", "limits"]


def run(name: str, out: pathlib.Path, mode: str = "in-process") -> dict:
    proc = subprocess.run([str(SUPERVISOR), "start", name, "--mode", mode, "--out", str(out)],
                          capture_output=True, text=True)
    summary = out / "summary.json"
    if not summary.exists():
        sys.exit(f"{name}: no summary.json: {proc.stderr}")
    return json.loads(summary.read_text())


def cell(s: dict) -> list:
    clear = s["min_clearance_m"]
    clearance = "no obstacle" if clear is None else (
        f"{clear * 1000:+.1f} mm (link {s['min_clearance_link']}, t = {s['min_clearance_time_s']:.2f} s)")
    status = "completed" if s["completed"] else f"aborted at {s['abort_time_s']:.2f} s"
    return [f"{s['tracking_error_max_m'] * 1000:.1f}", f"{s['tracking_error_rms_m'] * 1000:.1f}", clearance,
            f"{s['max_active_constraints']}/{s['redundancy']}", f"{s['peak_torque_nm']:.0f}", status]


def spatial_cell(s: dict) -> list:
    clearance = f"{s['min_clearance_m'] * 1000:+.1f} mm (link {s['min_clearance_link']})"
    status = "completed" if s["completed"] else f"aborted at {s['abort_time_s']:.2f} s"
    lat = s.get("latency_us") or {}
    rtt = lat.get("rtt")
    latency = f"{rtt['p50']:.1f} / {rtt['p99']:.1f}" if rtt else "-"
    return [f"{s['tracking_error_max_after_1s_m'] * 1000:.1f} / {s['tracking_error_rms_after_1s_m'] * 1000:.1f}",
            f"{s['start_error_max_m'] * 1000:.1f}", clearance, f"{s['max_active_constraints']}/{s['redundancy']}",
            f"{s['peak_torque_nm']:.1f}", f"{s['deadline_misses']} / {s['overruns']}", latency, status]


def constraint_cell(s: dict) -> list:
    equalities = "; ".join(f"{e['function']}: {e['error_max'] * 1000:.1f} / {e['error_rms'] * 1000:.1f} m{e['unit']}"
                           for e in s.get("equality_constraints", [])) or "-"
    margins = s.get("joint_limit_margins_rad")
    if margins:
        joint = min(range(len(margins)), key=lambda k: margins[k])
        margin = f"{margins[joint]:.3f} rad (joint {joint + 1})"
    else:
        margin = "-"
    clear = s["min_clearance_m"]
    clearance = "-" if clear is None else f"{clear * 1000:+.1f} mm"
    status = "completed" if s["completed"] else f"aborted at {s['abort_time_s']:.2f} s"
    return [f"{s['tracking_error_max_m'] * 1000:.1f} / {s['tracking_error_rms_m'] * 1000:.1f}", equalities, margin,
            clearance, f"{s['max_active_constraints']}/{s['redundancy']}",
            f"{s['deadline_misses']} / {s['overruns']}", status]


def three_modes(names, tmp, columns) -> None:
    aborts = []
    for name in names:
        rows = {}
        for mode in ("in-process", "lockstep", "realtime"):
            out = pathlib.Path(tmp) / f"{name}-{mode}"
            s = run(name, out, mode)
            rows[mode] = (out / "trajectory.csv").read_bytes()
            same = "= in-process" if mode != "in-process" and rows[mode] == rows["in-process"] else (
                "-" if mode == "in-process" else "differ")
            print("| " + " | ".join([name, mode] + columns(s) + [same]) + " |")
            if s["aborted"]:
                aborts.append(f"- {name} {mode}: aborted at {s['abort_time_s']:.3f} s: {s['abort_reason']}")
    if aborts:
        print()
        print("\n".join(aborts))


def main() -> None:
    print("| scenario | variant | max error (mm) | RMS error (mm) | min clearance | max active c/r | peak torque (N m) | outcome |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENARIOS:
            for variant, full in (("shipped", name), ("paper-exact", f"paper-exact/{name}")):
                s = run(full, pathlib.Path(tmp) / full.replace("/", "-"))
                print("| " + " | ".join([name, variant] + cell(s)) + " |")
        for name in CONSTRAINED:
            s = run(name, pathlib.Path(tmp) / name)
            print("| " + " | ".join([name, "equality / limits"] + cell(s)) + " |")
        for name in SPATIAL:
            s = run(name, pathlib.Path(tmp) / name)
            print("| " + " | ".join([name, "spatial, 7 joints"] + cell(s)) + " |")
        print()
        print("| scenario | mode | error after 1 s max / RMS (mm) | first second max (mm) | min clearance "
              "| max active c/r | peak torque (N m) | misses / overruns | rtt p50 / p99 (us) | outcome | rows |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        three_modes(SPATIAL, tmp, spatial_cell)
        print()
        print("| scenario | mode | error max / RMS (mm) | equality max / RMS | smallest limit margin "
              "| min clearance | max active c/r | misses / overruns | outcome | rows |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        three_modes(CONSTRAINED, tmp, constraint_cell)


if __name__ == "__main__":
    main()
