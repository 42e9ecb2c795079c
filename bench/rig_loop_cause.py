"""Why the rig loop stalls on the harder twin (issue 18): the friction error moves with the command.

    PYTHONPATH=. .venv/bin/python bench/rig_loop_cause.py [--robot smart_six] [--scenario braking] [--mode gyro]
        [--duration 60] [--iterations 5] [--friction 1 0.5 0] [--gain 1 0.7] [--friction-aware]

For each twin friction scale (harder twin, seed 7) × learning gain: run → play → iterate, ``iterations`` times
(the log on the run's clock, offset 0, L fitted to the first measured run as ``workbench iterate`` does). Per
iteration it prints the judged channels' NRMSE of ``meas_*`` (the verdict's figure), the part of it the loop cannot
learn (the joint error outside Q's pass band alone), and — the measurement that names the cause — how far the
change of the joint error after an update departs from the change the loop's linear model predicts
(RMS(measured change − predicted change) / RMS(predicted change) per joint; 0 for a linear arm), with the NRMSE
the model predicted for that play. The loop takes the linear step (``iterate --linear-step``), whose premise
this measures; ``--friction-aware``: iterate's default step instead (the prediction printed stays the linear one).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.cli import main as cli  # noqa: E402
from pipeline.evaluation.metrics import MODE_CHANNELS, MetricsParams, signal_metrics  # noqa: E402
from pipeline.kinematics.imu import virtual_imu  # noqa: E402
from pipeline.kinematics.robots import load_robot  # noqa: E402
from pipeline.programs.rundir import load_run  # noqa: E402
from pipeline.rig.learning.ilc import q_filter  # noqa: E402
from pipeline.rig.learning.iterate import iterate  # noqa: E402
from pipeline.rig.tracking import TrackingModel, simulate_tracking  # noqa: E402
from pipeline.rig.twin import play, twin_params  # noqa: E402

SEED = 7


def _nrmse(run, robot, error: np.ndarray, channels: tuple[str, ...]) -> dict[str, float]:  # noqa: ANN001
    imu = virtual_imu(robot, run.t, run.ideal - error, run.period)
    readings = np.hstack([imu.specific_force, imu.angular_rate])
    metrics, _ = signal_metrics(np.asarray(run.reference_imu), readings, 1.0 / run.period, MetricsParams())
    return {c: metrics[c].nrmse for c in channels}


def _pct(values: dict[str, float]) -> str:
    return " / ".join(f"{100 * v:.2f}" for v in values.values())


def case(folder: Path, args: argparse.Namespace, friction: float, gain: float) -> None:
    (folder / "params.json").write_text(json.dumps({"scenario": {"duration": args.duration}}))
    current = folder / "it0"
    assert cli(["run", "--scenario", args.scenario, "--robot", args.robot, "--mode", args.mode, "--params",
                str(folder / "params.json"), "--out", str(current), "--quiet"]) == 0
    first = load_run(current, with_imu=True)
    robot = load_robot(first.robot)
    channels = MODE_CHANNELS[args.mode]
    twin = twin_params(args.robot, "harder", seed=SEED, friction_scale=friction)
    errors, commands, plant = [], [], None
    print(f"\n{args.robot} {args.scenario} {args.mode} {args.duration:g} s, harder twin, friction ×{friction:g}, "
          f"gain {gain:g}: NRMSE % {' / '.join(channels)}")
    for k in range(args.iterations + 1):
        run = load_run(current)
        log = play(twin, run.t, np.asarray(run.command))
        errors.append(first.ideal - np.asarray(log.q))
        commands.append(np.asarray(run.command))
        spectrum = np.fft.rfft(errors[-1], axis=0)
        passband = q_filter(np.fft.rfftfreq(errors[-1].shape[0], run.period), 15.0)[:, None]
        outside = np.fft.irfft(spectrum * (1.0 - passband), n=errors[-1].shape[0], axis=0)
        line = (f"  play {k}: meas {_pct(_nrmse(first, robot, errors[-1], channels))}; outside Q (15 Hz) alone "
                f"{_pct(_nrmse(first, robot, outside, channels))}")
        if k >= 2 and plant is not None:
            change = simulate_tracking(plant, commands[-1], run.period) - simulate_tracking(plant, commands[-2],
                                                                                            run.period)
            predicted = errors[-2] - change
            share = (np.sqrt(np.mean((errors[-1] - predicted) ** 2, axis=0))
                     / np.sqrt(np.mean((predicted - errors[-2]) ** 2, axis=0)))
            line += (f"; the model predicted {_pct(_nrmse(first, robot, predicted, channels))}; change off the "
                     f"prediction by {np.array2string(share, precision=2)} of it")
        print(line, flush=True)
        if k == args.iterations:
            break
        names = json.loads((current / "report.json").read_text())["robot"]["joint_names"]
        path = folder / f"log{k}.csv"
        with path.open("w") as handle:
            handle.write("t," + ",".join(f"q_{n}" for n in names) + "\n")
            np.savetxt(handle, np.column_stack([log.t, log.q]), delimiter=",", fmt="%.12g")
        step = {} if args.friction_aware else {"friction": None}
        result = iterate(current, path, folder / f"it{k + 1}", offset=0.0, gain=gain, **step)
        tracking = result.report["loop"]["tracking"]
        plant = TrackingModel(tracking["delay_s"], tuple(tracking["natural_frequency_hz"]),
                              tuple(tracking["damping"]))
        current = folder / f"it{k + 1}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="smart_six")
    parser.add_argument("--scenario", default="braking")
    parser.add_argument("--mode", default="gyro")
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--friction", type=float, nargs="+", default=[1.0, 0.5, 0.0])
    parser.add_argument("--gain", type=float, nargs="+", default=[1.0])
    parser.add_argument("--friction-aware", action="store_true", help="iterate's default step, not the linear one")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for friction in args.friction:
            for gain in args.gain:
                folder = Path(tmp) / f"friction{friction:g}-gain{gain:g}"
                folder.mkdir()
                case(folder, args, friction, gain)


if __name__ == "__main__":
    main()
