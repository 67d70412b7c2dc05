#!/usr/bin/env python3
"""Runs the four scenarios, shipped and paper-exact, in-process, and prints the
README's results table from their summary.json files.

    cargo build --release -p supervisor && python3 scripts/results_table.py
"""
import json
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
SUPERVISOR = ROOT / "target" / "release" / "supervisor"
SCENARIOS = ["wrap", "two-obstacles", "moving-obstacle", "rectangle"]


def run(name: str, out: pathlib.Path) -> dict:
    proc = subprocess.run([str(SUPERVISOR), "start", name, "--mode", "in-process", "--out", str(out)],
                          capture_output=True, text=True)
    summary = out / "summary.json"
    if not summary.exists():
        sys.exit(f"{name}: no summary.json: {proc.stderr}")
    return json.loads(summary.read_text())


def cell(s: dict) -> list:
    clear = s["min_clearance_m"]
    clearance = f"{clear * 1000:+.1f} mm (link {s['min_clearance_link']}, t = {s['min_clearance_time_s']:.2f} s)"
    status = "completed" if s["completed"] else f"aborted at {s['abort_time_s']:.2f} s"
    return [f"{s['tracking_error_max_m'] * 1000:.1f}", f"{s['tracking_error_rms_m'] * 1000:.1f}", clearance,
            f"{s['max_active_constraints']}/{s['redundancy']}", f"{s['peak_torque_nm']:.0f}", status]


def main() -> None:
    print("| scenario | variant | max error (mm) | RMS error (mm) | min clearance | max active c/r | peak torque (N m) | outcome |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENARIOS:
            for variant, full in (("shipped", name), ("paper-exact", f"paper-exact/{name}")):
                s = run(full, pathlib.Path(tmp) / full.replace("/", "-"))
                print("| " + " | ".join([name, variant] + cell(s)) + " |")


if __name__ == "__main__":
    main()
