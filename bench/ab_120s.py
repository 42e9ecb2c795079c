"""Interleaved A/B of the 120 s traction pipeline between two trees (issue 23): on a machine whose timings scatter by
±10–20 % from run to run, two trees measured minutes apart cannot be compared; alternating child processes of each,
round by round (the order flipped every round), can.

    .venv/bin/python bench/ab_120s.py TREE_A TREE_B [--rounds 4] [--runs 5]

Each child imports its own tree (``PYTHONPATH``), runs the pipeline once to warm it, then ``--runs`` times with
scenario generation and without (a fresh :class:`~pipeline.runner.StagedPipeline` each time, nothing cached), and
prints wall and CPU seconds and the stage timings; the script prints each round and the medians per tree. A tree
is any checkout of this project (``git worktree add --detach DIR COMMIT``) whose numba caches are warm
(``python -m app.cli warmup`` in it first)."""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CHILD = r'''
import json, sys, time
sys.path.insert(0, ".")
from bench.bench_pipeline import pipeline_params
from pipeline.runner import StagedPipeline
params = pipeline_params("traction", duration=120.0)
scenario = StagedPipeline().run(params).scenario
out = {"with": [], "with_cpu": [], "without": [], "stages": []}
for _ in range(RUNS):
    wall, cpu = time.perf_counter(), time.process_time()
    result = StagedPipeline().run(params)
    out["with"].append(time.perf_counter() - wall)
    out["with_cpu"].append(time.process_time() - cpu)
    out["stages"].append(result.timings)
    wall = time.perf_counter()
    StagedPipeline().run(params, scenario)
    out["without"].append(time.perf_counter() - wall)
print(json.dumps(out))
'''


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs=2, help="two checkouts of the project")
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--runs", type=int, default=5, help="runs per child (each with and without generation)")
    args = parser.parse_args()
    keys = ("with", "with_cpu", "without", "stages")
    results: dict[str, dict[str, list]] = {tree: {k: [] for k in keys} for tree in args.trees}
    for round_ in range(args.rounds):
        for tree in args.trees if round_ % 2 == 0 else args.trees[::-1]:
            done = subprocess.run([sys.executable, "-c", CHILD.replace("RUNS", str(args.runs))], cwd=tree,
                                  env={**os.environ, "PYTHONPATH": tree}, capture_output=True, text=True, check=True)
            out = json.loads(done.stdout)
            for key in keys:
                results[tree][key] += out[key]
            print(f"round {round_} {tree}: with {statistics.median(out['with']):.3f} s (CPU "
                  f"{statistics.median(out['with_cpu']):.3f}), without {statistics.median(out['without']):.3f} s, "
                  f"load {os.getloadavg()[0]:.1f}", flush=True)
    for tree, r in results.items():
        stages = {s: round(statistics.median(x[s] for x in r["stages"]) * 1e3, 1) for s in r["stages"][0]}
        print(f"{tree}: n={len(r['with'])} with generation {statistics.median(r['with']):.3f} s (CPU "
              f"{statistics.median(r['with_cpu']):.3f}), without {statistics.median(r['without']):.3f} s; "
              f"stages ms {stages}")


if __name__ == "__main__":
    main()
