"""Mutation testing of the core packages with cosmic-ray (`make mutate`), one session per package.

cosmic-ray mutates the source files on disk, one mutant at a time, and runs a test command against each; so this
script first copies the project (numba's kernel caches included, mtimes kept, so nothing recompiles) into a
scratch tree and works only there: an interrupted round never leaves a mutant in the working tree.

For each package of ``bench/mutate.toml``: ``cosmic-ray init`` lists the mutants, the excluded operators (and,
with ``--sample N``, all but a seeded random N of the rest) are marked skipped, a baseline run checks that the
package's tests pass unmutated, ``cosmic-ray exec`` runs the mutants (``pytest -x`` on that package's test files,
timeout per mutant), and the results go to ``<out>/report.json`` and ``<out>/report.md``: killed / run per
package and every surviving mutant with its diff, for triage (equivalent, or a test to write). Each test run goes
through ``bench/mutant_run.py``, which sets aside numba's caches of the kernels that call into the mutated file
(numba checks only a kernel's own file: without this a mutant in a kernel called from another file's kernel ran
the unmutated code and survived).

    python bench/mutate.py                         # every mutant of every core package (hours on 2 cores)
    python bench/mutate.py --sample 12 --seed 22   # a seeded sample of 12 mutants per package
    python bench/mutate.py --packages rig,washout --sample 5
    python bench/mutate.py --only-survivors build/mutate/report.json   # re-run earlier survivors (after new tests)
"""

from __future__ import annotations

import argparse
import difflib
import json
import os
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from cosmic_ray.commands import init as cosmic_init
from cosmic_ray.modules import find_modules
from cosmic_ray.mutating import mutate_code
from cosmic_ray.plugins import get_operator
from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import TestOutcome, WorkerOutcome, WorkResult

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mutant_run import source_hashes  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "bench" / "mutate.toml"
_NOT_COPIED = shutil.ignore_patterns(".git", ".venv", "build", "mutants", "*.sqlite", ".ruff_cache", ".pytest_cache")


def _copy_tree(target: Path) -> None:
    """The project into ``target`` (mtimes kept: numba's caches stay valid for the copy's own paths)."""
    if target.exists():
        shutil.rmtree(target)
    shutil.copytree(ROOT, target, ignore=_NOT_COPIED, symlinks=True)


def _mutant_key(item) -> tuple:
    mutation = item.mutations[0]
    return (str(mutation.module_path), tuple(mutation.start_pos), mutation.operator_name, mutation.occurrence)


def _position(item) -> tuple[str, int, str]:
    mutation = item.mutations[0]
    return (str(mutation.module_path), mutation.start_pos[0], mutation.operator_name)


def _change(diff: str | None) -> tuple[str, ...]:
    """The removed and added lines of a mutant's diff (its hunk header's line numbers left out)."""
    return tuple(line.strip() for line in (diff or "").splitlines()
                 if line[:1] in "+-" and not line.startswith(("+++", "---")))


def _change_of(item) -> tuple[str, ...]:
    mutation = item.mutations[0]
    operator = get_operator(mutation.operator_name)(**mutation.operator_args)
    source = mutation.module_path.read_text()
    mutated = mutate_code(source, operator, mutation.occurrence)
    if mutated is None:
        return ()
    lines = difflib.unified_diff(source.split("\n"), mutated.split("\n"), lineterm="")
    return _change("\n".join(lines))


def _line_text(module: str, line: int) -> str:
    return Path(module).read_text().splitlines()[line - 1].strip()


def _identity(module: str, line: int, operator: str) -> tuple[str, str, str]:
    """A mutant by module, operator and the text of its line: survives edits that shift lines elsewhere."""
    return (module, operator, _line_text(module, line))


def _select(db: WorkDB, exclude: list[str], sample: int, seed: int, keep: tuple[set, set] | None) -> int:
    """Mark skipped every mutant not to run; return how many will run."""
    items = sorted(db.pending_work_items, key=_mutant_key)
    runnable = [it for it in items if not any(it.mutations[0].operator_name.startswith(op) for op in exclude)]
    if keep is not None:  # an earlier round's survivors: same line text, then the same change exactly
        runnable = [it for it in runnable if _identity(*_position(it)) in keep[0]]
        runnable = [it for it in runnable if _change_of(it) in keep[1]]
    elif sample > 0 and sample < len(runnable):
        runnable = random.Random(seed).sample(runnable, sample)
    chosen = {it.job_id for it in runnable}
    skipped = [it.job_id for it in items if it.job_id not in chosen]
    if skipped:
        db.set_multiple_results(skipped, WorkResult(output="not selected", worker_outcome=WorkerOutcome.SKIPPED))
    return len(chosen)


def _run_package(name: str, spec: dict, settings: dict, args, tree: Path, out: Path, keep) -> dict:
    tests = " ".join(spec["tests"])
    # pytest through bench/mutant_run.py: numba's caches of the kernels that call into the mutated file are set aside
    command = (f"nice -n 10 {sys.executable} {tree / 'bench' / 'mutant_run.py'} --pristine {out / 'pristine.json'} "
               f"-- {tests}")
    config = out / f"{name}.toml"
    config.write_text(
        "[cosmic-ray]\n"
        f"module-path = {json.dumps(spec['modules'])}\n"
        f"timeout = {float(args.timeout or settings['timeout'])}\n"
        "excluded-modules = []\n"
        f"test-command = {json.dumps(command)}\n\n"
        "[cosmic-ray.distributor]\nname = \"local\"\n"
    )
    session = out / f"{name}.sqlite"
    session.unlink(missing_ok=True)
    os.chdir(tree)
    with use_db(str(session), WorkDB.Mode.create) as db:
        modules = sorted(find_modules([Path(m) for m in spec["modules"]]))
        cosmic_init(modules, db, {})
        total = db.num_work_items
        chosen = _select(db, settings.get("exclude-operators", []), args.sample, args.seed, keep)
    started = time.perf_counter()
    if chosen and not args.no_baseline:
        baseline = subprocess.run(command, shell=True, capture_output=True, text=True)
        if baseline.returncode != 0:
            sys.exit(f"mutate: the {name} tests fail unmutated; fix them first:\n{baseline.stdout[-2000:]}")
    baseline_s = time.perf_counter() - started
    if chosen:
        cosmic_ray = str(Path(sys.executable).with_name("cosmic-ray"))
        subprocess.run([cosmic_ray, "exec", str(config), str(session)], check=True, cwd=tree)
    elapsed = time.perf_counter() - started
    with use_db(str(session), WorkDB.Mode.open) as db:
        by_job = {it.job_id: it for it in db.work_items}
        killed, survivors, incompetent = 0, [], 0
        for job_id, result in db.results:
            if result.worker_outcome == WorkerOutcome.SKIPPED:
                continue
            if result.test_outcome == TestOutcome.SURVIVED:
                m = by_job[job_id].mutations[0]
                survivors.append({"module": str(m.module_path), "line": m.start_pos[0], "operator": m.operator_name,
                                  "occurrence": m.occurrence, "text": _line_text(str(m.module_path), m.start_pos[0]),
                                  "diff": result.diff})
            elif result.test_outcome == TestOutcome.INCOMPETENT:
                incompetent += 1
            else:
                killed += 1
    return {"package": name, "mutants": total, "run": chosen, "killed": killed, "incompetent": incompetent,
            "survived": len(survivors), "seconds": round(elapsed, 1), "baseline_seconds": round(baseline_s, 1),
            "survivors": sorted(survivors, key=lambda s: (s["module"], s["line"]))}


def _markdown(results: list[dict], args) -> str:
    lines = [f"mutation round: sample {args.sample or 'all'} per package, seed {args.seed}", "",
             "| package | mutants | run | killed | survived | incompetent | killed/run | time (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in results:
        rate = f"{100 * r['killed'] / max(1, r['killed'] + r['survived']):.0f} %"
        lines.append(f"| {r['package']} | {r['mutants']} | {r['run']} | {r['killed']} | {r['survived']} | "
                     f"{r['incompetent']} | {rate} | {r['seconds']} |")
    for r in results:
        for s in r["survivors"]:
            lines += ["", f"### {r['package']}: {s['module']}:{s['line']} {s['operator']} #{s['occurrence']}", "",
                      "```diff", (s["diff"] or "").strip(), "```"]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    settings_all = tomllib.loads(CONFIG.read_text())
    settings, packages = settings_all["settings"], settings_all["packages"]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--packages", default=",".join(packages), help="comma-separated, of bench/mutate.toml")
    parser.add_argument("--sample", type=int, default=0, help="seeded random N mutants per package (0: all)")
    parser.add_argument("--seed", type=int, default=settings["seed"])
    parser.add_argument("--timeout", type=float, default=None, help="s per mutant (default: bench/mutate.toml)")
    parser.add_argument("--out", type=Path, default=ROOT / "build" / "mutate")
    parser.add_argument("--only-survivors", type=Path, default=None, help="report.json of an earlier round")
    parser.add_argument("--no-baseline", action="store_true", help="skip the unmutated run of each package's tests")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.packages.split(",") if n.strip()]
    unknown = [n for n in names if n not in packages]
    if unknown:
        parser.error(f"--packages: unknown {', '.join(unknown)}; choose from {', '.join(packages)}")
    earlier = json.loads(args.only_survivors.read_text()) if args.only_survivors else None
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    tree = out / "tree"
    _copy_tree(tree)
    (out / "pristine.json").write_text(json.dumps(source_hashes(tree)))
    os.environ["PYTHONPATH"] = str(tree)
    results = []
    for name in names:
        keep = None
        if earlier is not None:
            survivors = [s for r in earlier["results"] if r["package"] == name for s in r["survivors"]]
            keep = ({(s["module"], s["operator"], s["text"]) for s in survivors},
                    {_change(s["diff"]) for s in survivors})
        results.append(_run_package(name, packages[name], settings, args, tree, out, keep))
        report = {"sample": args.sample, "seed": args.seed, "results": results}
        (out / "report.json").write_text(json.dumps(report, indent=1))
        (out / "report.md").write_text(_markdown(results, args))
        r = results[-1]
        print(f"mutate {name}: {r['killed']}/{r['killed'] + r['survived']} killed, {r['incompetent']} incompetent, "
              f"{r['seconds']} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
