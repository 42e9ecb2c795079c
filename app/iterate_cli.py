"""``workbench iterate``: one learning step from a measured run (pipeline/rig/learning; issue 18).

    workbench iterate --run DIR --measured LOG --out DIR2 [--rig rig.json] [--offset S]
                      [--measured-format auto|csv|rtde|rosbag2|c4g] [--bandwidth-uncertainty 0.3]
                      [--delay-uncertainty 0.004] [--gain 1] [--linear-step] [--step-back]
                      [--imu REC]
"""

from __future__ import annotations

import argparse

from pipeline.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``iterate`` on the ``workbench`` sub-command parser."""
    p = sub.add_parser("iterate", help="learn the next command from a measured run (iterative learning control)")
    p.add_argument("--run", required=True, help="the run folder whose cmd_* the arm played")
    p.add_argument("--measured", required=True, help="what the arm did: t,q_<joint> CSV (also our UR replay "
                   "record), a ur_rtde RTDE recording, a rosbag2 folder with /joint_states, or a C4G Open log")
    p.add_argument("--out", required=True, help="the next run folder (written whole, or not at all)")
    p.add_argument("--measured-format", default="auto", choices=("auto", "csv", "rtde", "rosbag2", "c4g"),
                   help="format of --measured (default: recognised from the file)")
    p.add_argument("--rig", help="rig.json from `workbench identify` (default: the run's own rig model)")
    p.add_argument("--offset", type=float, help="log time minus run time, s, when known (a log on the run's "
                   "clock: 0); default: estimated by cross-correlation")
    p.add_argument("--bandwidth-uncertainty", type=float, default=0.30,
                   help="how far each joint's bandwidth may be from the model, fraction (default 0.30)")
    p.add_argument("--delay-uncertainty", type=float, default=0.004,
                   help="how far the delay may be from the model, s (default 0.004)")
    p.add_argument("--no-fit", action="store_true", help="learn with the run's own rig model instead of one "
                   "fitted to the first measured run")
    p.add_argument("--gain", type=float, default=1.0, help="learning gain on the model inverse (default 1)")
    p.add_argument("--linear-step", action="store_true", help="the linear update u + L·e alone, without the "
                   "friction-aware model (reversal error, creeping joints not pushed)")
    p.add_argument("--step-back", action="store_true", help="a joint whose speed error grew by more than 10 %% "
                   "since the play before goes halfway back to the command before (default: off)")
    p.add_argument("--imu", help="a trusted reference IMU's recording of the play (sensor-test formats, in the "
                   "sensor frame's axes) whose error is learned instead of the encoders' above 0.1 Hz")
    p.add_argument("--quiet", action="store_true", help="print only the written folder")


def run(args: argparse.Namespace) -> int:
    """Run one iteration; returns the exit code (0 written; bad input raises a WorkbenchError: exit 2)."""
    from pipeline.rig.learning.ilc import Uncertainty
    from pipeline.rig.learning.iterate import DEFAULT_FRICTION, iterate

    if not (0.0 <= args.bandwidth_uncertainty < 1.0):
        raise InputError(f"--bandwidth-uncertainty: {args.bandwidth_uncertainty!r} must be in [0, 1)")
    if not (0.0 <= args.delay_uncertainty <= 0.1):
        raise InputError(f"--delay-uncertainty: {args.delay_uncertainty!r} s must be in [0, 0.1]")
    result = iterate(args.run, args.measured, args.out, rig_file=args.rig, offset=args.offset,
                     measured_format=args.measured_format,
                     uncertainty=Uncertainty(args.bandwidth_uncertainty, args.delay_uncertainty), gain=args.gain,
                     identify_from_run=not args.no_fit, friction=None if args.linear_step else DEFAULT_FRICTION,
                     safeguard=args.step_back, imu=args.imu)
    if not args.quiet:
        print(summary_lines(result.report))
    print(f"wrote {args.out}")
    return 0


def summary_lines(report: dict) -> str:
    """The iteration table and the verdict of a report written by ``iterate`` (text, one line per iteration; the
    rows are :func:`pipeline.rig.learning.table.iteration_table`'s, the tab's too)."""
    from pipeline.rig.learning.table import iteration_table

    return iteration_table(report).text()
