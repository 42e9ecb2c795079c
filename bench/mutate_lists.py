"""Check bench/mutate.toml's test lists with coverage: lines of a package the whole suite covers but its list does
not point at test files missing from the list (issue 22).

Run the suite once under coverage with per-test contexts, then this script::

    printf '[run]\\nsource = pipeline\\ndynamic_context = test_function\\n' > /tmp/cov/rc
    # (data_file = /tmp/cov/.coverage in the same [run] section)
    coverage run --rcfile=/tmp/cov/rc -m pytest -q -p no:cacheprovider --ignore-glob='tests/test_browser*'
    python bench/mutate_lists.py /tmp/cov/.coverage            # per package: lines, and the files that cover them

Caveats: lines run at import (module level, ``def`` lines) are credited to the first test that imported the module,
and results of cached builders to the first test that built them, so a few lines per module show up as gaps that
are not; ``@njit`` kernels are not traced at all.
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from coverage import CoverageData

ROOT = Path(__file__).resolve().parent.parent


def gaps(data: CoverageData, package: str, listed: set[str]) -> tuple[int, int, dict]:
    """(lines the suite covers, lines the list covers, {module: {covering test files: [lines]}})."""
    suite = covered = 0
    missing: dict[str, dict[tuple[str, ...], list[int]]] = collections.defaultdict(
        lambda: collections.defaultdict(list))
    for measured in sorted(data.measured_files()):
        relative = os.path.relpath(measured, ROOT)
        if not relative.startswith(f"pipeline/{package}/"):
            continue
        for line, contexts in (data.contexts_by_lineno(measured) or {}).items():
            files = {c.split(".")[0] for c in contexts if c.startswith("test_")}
            if not files:
                continue
            suite += 1
            if files & listed:
                covered += 1
            else:
                missing[relative][tuple(sorted(files))[:4]].append(line)
    return suite, covered, missing


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path, help="coverage data file of the whole suite, with test_function contexts")
    parser.add_argument("--packages", default="", help="comma-separated (default: all of bench/mutate.toml)")
    args = parser.parse_args(argv)
    packages = tomllib.loads((ROOT / "bench" / "mutate.toml").read_text())["packages"]
    names = [n for n in args.packages.split(",") if n] or list(packages)
    data = CoverageData(basename=str(args.data))
    data.read()
    if not data.measured_contexts() - {""}:
        sys.exit("mutate_lists: the data has no per-test contexts; run coverage with dynamic_context = test_function")
    for name in names:
        listed = {Path(t).stem for t in packages[name]["tests"]}
        suite, covered, missing = gaps(data, name, listed)
        print(f"{name}: the suite covers {suite} lines, its list {covered}; {suite - covered} only by other files")
        for module, by_files in missing.items():
            for files, lines in sorted(by_files.items(), key=lambda item: -len(item[1])):
                print(f"    {module}: {len(lines)} lines ({', '.join(map(str, lines[:8]))}"
                      f"{' …' if len(lines) > 8 else ''}) covered by {', '.join(files)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
