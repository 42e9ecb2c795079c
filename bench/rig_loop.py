"""Figures of the rig loop (issue 18, item 7): error per iteration of ``workbench iterate`` on the digital twin.

    PYTHONPATH=. .venv/bin/python bench/rig_loop.py [--iterations 5] [--quick] [--gain 1] [--linear-step]
        [--drift-speed 0.003] [--only accel gyro robust] [--json out.json]

For robot × scenario (60 s) × twin variant (nominal, harder; seeded) × mode: run (the robot's default rig model,
pre-compensated), then play on the twin → write the joint log (``t,q_<joint>`` CSV) → ``iterate`` (the log on the
run's clock: offset 0), 5 times. Per iteration: NRMSE (no time shift, the verdict's figure) and energetic
coherence (0.2–10 Hz) of the judged channels of ``meas_*`` (virtual IMU of the measured joints, what the verdict
uses) against the reference; beside them the twin's own accelerometer/gyro (``TwinLog``), the joint RMS error, and
the CPU time (``time.process_time``: the machine may be shared, wall time then says little) of ``iterate`` and of
the twin's play. Gyro mode also on the harder twin without friction (``friction_scale=0``): the cause of the wy
stall (see tests/test_rig_loop.py). ``iterate`` takes its default, the friction-aware step
(pipeline/rig/learning/friction.py); ``--linear-step``: the linear update u + L·e alone, as before it.

Robustness: the harder twin is identified (``workbench excitation`` → twin → ``identify``), the loop learns with
that rig.json, and the twin's friction is doubled after the identification (``friction_scale=2``).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.cli import main as cli  # noqa: E402
from pipeline.evaluation.metrics import MODE_CHANNELS, MetricsParams, signal_metrics  # noqa: E402
from pipeline.programs.rundir import load_run  # noqa: E402
from pipeline.rig.learning.iterate import iterate  # noqa: E402
from pipeline.rig.twin import play, twin_params  # noqa: E402

SEED = 7


def _write_log(path: Path, t: np.ndarray, q: np.ndarray, names: list[str]) -> Path:
    with path.open("w") as handle:
        handle.write("t," + ",".join(f"q_{n}" for n in names) + "\n")
        np.savetxt(handle, np.column_stack([t, q]), delimiter=",", fmt="%.12g")
    return path


def identified_rig(robot: str, variant: str, folder: Path) -> Path:
    """excitation → the twin (nominal friction) → identify: the rig.json an engineer would have.

    The excitation is written at 2 ms, the period the loop below plays its commands at (a run's cmd_*), not at the
    robot's controller cycle that ``workbench excitation`` uses (8 ms on a CB-series UR10): a model identified from
    8-ms rows carries their hold, which 2-ms commands do not have (robust UR10 traction fy 3.09 % after four
    updates with it, 1.53 % with 2-ms rows)."""
    from pipeline.kinematics.robots import load_robot
    from pipeline.rig.excitation import ExcitationParams, write_excitation
    from pipeline.rig.identify import identify, read_joint_log, write_identification

    write_excitation(load_robot(robot), folder / "excitation", ExcitationParams(period=0.002, reversal_segment=6.0))
    commanded = read_joint_log(folder / "excitation" / "excitation.csv", "commanded")
    log = play(twin_params(robot, variant, seed=SEED), commanded.t, commanded.q)
    measured = _write_log(folder / "excitation_measured.csv", log.t, log.q, [c[2:] for c in commanded.columns])
    result = identify(commanded, read_joint_log(measured, "measured"))
    write_identification(result, folder / "rig.json", "excitation.csv", measured.name)
    return folder / "rig.json"


def loop_case(folder: Path, robot: str, scenario: str, mode: str, variant: str, iterations: int,
              friction_scale: float = 1.0, rig: Path | None = None, duration: float = 60.0,
              gain: float = 1.0, linear_step: bool = False, drift_speed: float | None = None,
              drift_groups: str | None = None, drift_range: float | None = None,
              clik_params: dict | None = None) -> list[dict]:
    """``clik_params``: further ``clik.*`` parameters of the run (the drift arguments win)."""
    params = folder / "params.json"
    drift = {"drift_speed": drift_speed, "drift_groups": drift_groups, "drift_range": drift_range}
    clik = {"clik": {**(clik_params or {}), **{k: v for k, v in drift.items() if v is not None}}}
    params.write_text(json.dumps({"scenario": {"duration": duration}, **clik}))
    current = folder / "it0"
    args = ["run", "--scenario", scenario, "--robot", robot, "--mode", mode, "--params", str(params),
            "--out", str(current), "--quiet"]
    assert cli(args) == 0
    twin = twin_params(robot, variant, seed=SEED, friction_scale=friction_scale)
    rows = []
    for k in range(iterations + 1):
        run = load_run(current)
        started = time.process_time()
        log = play(twin, run.t, np.asarray(run.command))
        play_seconds = time.process_time() - started
        own, _ = signal_metrics(np.asarray(run.reference_imu), log.readings, 1.0 / run.period, MetricsParams())
        row = {"iteration": k, "play_s": play_seconds,
               "twin_own": {c: own[c].nrmse for c in MODE_CHANNELS[mode]},
               "twin_own_coherence": {c: own[c].energetic_coherence for c in MODE_CHANNELS[mode]}}
        if k < iterations:
            names = json.loads((current / "report.json").read_text())["robot"]["joint_names"]
            path = _write_log(folder / f"log{k}.csv", log.t, log.q, names)
            started = time.process_time()
            step = {"friction": None} if linear_step else {}
            result = iterate(current, path, folder / f"it{k + 1}", offset=0.0, rig_file=rig, gain=gain, **step)
            row["iterate_s"] = time.process_time() - started
            entry = result.entry
            row["meas"] = {c: entry["channels"][c]["nrmse"] for c in MODE_CHANNELS[mode]}
            row["meas_band"] = {c: entry["channels"][c]["nrmse_band"] for c in MODE_CHANNELS[mode]}
            row["meas_coherence"] = {c: entry["channels"][c]["energetic_coherence"] for c in MODE_CHANNELS[mode]}
            row["joint_rms_error_mrad"] = 1000 * float(np.sqrt(np.sum(np.square(entry["joint_rms_error_rad"]))))
            row["q_cutoff_hz"] = entry["q_cutoff_hz"]
            current = folder / f"it{k + 1}"
        rows.append(row)
    return rows


def _pct(values: dict | None) -> str:
    if not values:
        return "—"
    return " / ".join("n/a" if v is None else f"{100 * v:.2f}" for v in values.values())


def _coh(values: dict | None) -> str:
    if not values:
        return "—"
    return " / ".join("n/a" if v is None else f"{v:.3f}" for v in values.values())


def table(title: str, results: dict[str, list[dict]]) -> str:
    lines = [f"### {title}", "",
             "| case | iter | meas_* NRMSE % | meas_* band NRMSE % | meas_* coherence | twin's own IMU NRMSE % "
             "| joint err mrad | Q cutoff Hz | iterate s CPU | play s CPU |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, rows in results.items():
        for row in rows:
            lines.append(
                f"| {name} | {row['iteration']} | {_pct(row.get('meas'))} | {_pct(row.get('meas_band'))} | "
                f"{_coh(row.get('meas_coherence'))} | "
                f"{_pct(row['twin_own'])} | {row.get('joint_rms_error_mrad', float('nan')):.4f} | "
                f"{row.get('q_cutoff_hz', float('nan')):.1f} | {row.get('iterate_s', float('nan')):.1f} | "
                f"{row['play_s']:.1f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="harder twin, braking and traction accel only")
    parser.add_argument("--json", help="also write the raw rows here")
    parser.add_argument("--gain", type=float, default=1.0, help="learning gain of every iterate (iterate --gain)")
    parser.add_argument("--linear-step", action="store_true", help="the linear update alone (iterate --linear-step)")
    parser.add_argument("--drift-speed", type=float, default=None,
                        help="gyro-mode null-space drift of the pitch joints, rad/s (clik.drift_speed; 0 = off)")
    parser.add_argument("--drift-groups", choices=("pitch", "parallel"), default=None,
                        help="which parallel-axis groups drift (clik.drift_groups)")
    parser.add_argument("--drift-range", type=float, default=None,
                        help="how far the sensor drifts before the drift reverses, m (clik.drift_range)")
    parser.add_argument("--robots", nargs="+", choices=("smart_six", "ur10"), default=("smart_six", "ur10"),
                        help="which robots to run")
    parser.add_argument("--only", nargs="+", choices=("accel", "gyro", "robust"), default=("accel", "gyro", "robust"),
                        help="which tables to run")
    args = parser.parse_args()
    started = time.perf_counter()
    cpu_started = time.process_time()
    cases = []
    for robot in args.robots:
        for scenario in ("braking", "traction"):
            for variant in (("harder",) if args.quick else ("nominal", "harder")):
                cases.append((robot, scenario, "accel", variant))
        if not args.quick:
            for scenario in ("braking", "traction"):
                cases.append((robot, scenario, "gyro", "harder"))
            cases.append((robot, "braking", "gyro", "harder, no friction"))
    results: dict[str, list[dict]] = {}
    robust: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for robot, scenario, mode, variant in [c for c in cases if c[2] in args.only]:
            name = f"{robot} {scenario} {mode} {variant}"
            folder = root / name.replace(" ", "-").replace(",", "")
            folder.mkdir()
            twin_variant, _, without = variant.partition(", ")
            results[name] = loop_case(folder, robot, scenario, mode, twin_variant, args.iterations,
                                      friction_scale=0.0 if without else 1.0, gain=args.gain,
                                      linear_step=args.linear_step, drift_speed=args.drift_speed,
                                      drift_groups=args.drift_groups, drift_range=args.drift_range)
            print(table(name, {name: results[name]}), flush=True)
        for robot in (args.robots if "robust" in args.only else ()):
            rig = identified_rig(robot, "harder", root / f"identify-{robot}")
            for scenario in ("braking", "traction"):
                name = f"{robot} {scenario} accel harder, identified, friction ×2"
                folder = root / name.replace(" ", "-").replace(",", "").replace(",", "").replace("×", "x")
                folder.mkdir()
                robust[name] = loop_case(folder, robot, scenario, "accel", "harder", args.iterations,
                                         friction_scale=2.0, rig=rig, gain=args.gain, linear_step=args.linear_step)
                print(table(name, {name: robust[name]}), flush=True)
    print(table("Error per iteration (L = the model fitted to the first measured run; twin parameters unknown to "
                "the loop)", results))
    print()
    print(table("Robustness: L from `identify` on the harder twin, then the twin's friction doubled", robust))
    print(f"\n{time.perf_counter() - started:.0f} s wall, {time.process_time() - cpu_started:.0f} s CPU in all")
    if args.json:
        Path(args.json).write_text(json.dumps({"loop": results, "robust": robust}, indent=1))


if __name__ == "__main__":
    main()
