"""The workbench's server share without a browser (issue 19 item 2): ``app.recompute.Recompute`` as the shell calls it
on ``braking`` (60 s by default), for changes of three kinds (the translation-x cutoff, the CLIK's Kp, the rig's
transport delay), each alternating between two values: when the preview (coarse pass) is delivered and when the
whole pass returns, wall and CPU of this process (all threads), medians in ms.

Usage (from the repository root)::

    .venv/bin/python bench/bench_recompute.py                 # 6 changes per kind
    .venv/bin/python bench/bench_recompute.py --changes 10 --duration 60

The browser's figures (``bench/bench_browser.py``) add the page's work and the websocket on top of these; this one
is cheap enough to run A/B against another tree (run it from each tree's root, alternating).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

from app.recompute import Recompute  # noqa: E402
from pipeline.files.params import ParameterSet  # noqa: E402
from pipeline.storage.atomic import atomic_write_text  # noqa: E402

KINDS = ("cutoff", "CLIK gain", "rig delay")


def changed(base: ParameterSet, kind: str, k: int) -> ParameterSet:
    """``base`` with the ``k``-th value of a change of ``kind`` (two values, alternating)."""
    if kind == "cutoff":
        washout = base.accel_washout
        axis = dataclasses.replace(washout.translation_x, cutoff_hz=(0.6, 1.0)[k % 2])
        return dataclasses.replace(base, accel_washout=dataclasses.replace(washout, translation_x=axis))
    if kind == "CLIK gain":
        return dataclasses.replace(base, clik=dataclasses.replace(base.clik, position_gain=(90.0, 110.0)[k % 2]))
    return dataclasses.replace(base, rig=dataclasses.replace(base.rig, model="second_order",
                                                             delay=(0.020, 0.025)[k % 2]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--changes", type=int, default=6, help="changes per kind (median; ≥ 5 advised)")
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of braking")
    parser.add_argument("--json", type=Path, help="also write the numbers to this JSON file")
    args = parser.parse_args(argv)
    if args.changes < 1 or not 0 < args.duration <= 3600:
        parser.error("--changes must be ≥ 1 and --duration in (0, 3600] s")
    base = ParameterSet()
    base = dataclasses.replace(base, scenario=dataclasses.replace(base.scenario, name="braking",
                                                                  duration=args.duration))
    recompute = Recompute()
    recompute.run(base, None, lambda _stage, _fraction: None, lambda: None,
                  on_preview=lambda _window, _result: None)  # the scenario, the caches, the compiled kernels
    load = os.getloadavg()
    print(f"braking {args.duration:g} s, {args.changes} changes per kind, medians in ms, load average "
          f"{load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")
    print(f"{'change':<10} {'preview':>8} {'whole':>8} {'whole CPU':>10}")
    summary: dict[str, dict[str, float]] = {}
    for kind in KINDS:
        previews, wholes, cpus = [], [], []
        for k in range(args.changes):
            start, cpu = time.perf_counter(), time.process_time()
            seen: list[float] = []
            recompute.run(changed(base, kind, k), None, lambda _stage, _fraction: None, lambda: None,
                          on_preview=lambda _window, _result: seen.append(time.perf_counter() - start))  # noqa: B023
            wholes.append(time.perf_counter() - start)
            cpus.append(time.process_time() - cpu)
            previews.extend(seen)
        row = {"preview_ms": 1e3 * statistics.median(previews) if previews else float("nan"),
               "whole_ms": 1e3 * statistics.median(wholes), "whole_cpu_ms": 1e3 * statistics.median(cpus)}
        summary[kind] = row
        print(f"{kind:<10} {row['preview_ms']:>8.0f} {row['whole_ms']:>8.0f} {row['whole_cpu_ms']:>10.0f}")
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(summary, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
