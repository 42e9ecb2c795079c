"""The test command of one mutant (``bench/mutate.py``): pytest with numba's caches kept honest.

numba's on-disk cache (``@njit(cache=True)``) checks only the source file of the cached function itself: a kernel
in ``servo.py`` that calls a kernel of ``friction.py`` keeps running the old ``friction.py`` code after that file
changes (numba's documentation, "Cache invalidation": changes in other files are not detected). A mutant in
``friction.py`` would then be tested against the unmutated code and counted as a survivor (found in sample F:
``rig/twin/friction.py`` ``*`` → ``&``, a type error, survived). So before the tests run, the cache files of the
mutated module and of every ``pipeline`` module that imports it, directly or through others, are moved aside
(those kernels compile afresh, with the mutant); afterwards the caches written during the run are deleted and
the originals moved back, so the next mutant starts from the unmutated caches.

The mutated module is the one whose text differs from ``--pristine`` (hashes of the tree written by mutate.py
before the round); with none (the baseline run) this is plain pytest.

    python bench/mutant_run.py --pristine OUT/pristine.json -- tests/test_x.py tests/test_y.py
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

_FROM = re.compile(r"^[ \t]*from[ \t]+(pipeline(?:\.\w+)*)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)", re.MULTILINE)
_IMPORT = re.compile(r"^[ \t]*import[ \t]+(pipeline(?:\.\w+)*)", re.MULTILINE)


def source_hashes(root: Path) -> dict[str, str]:
    """sha256 of every ``pipeline/**/*.py`` under ``root``, by path relative to it."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted((root / "pipeline").rglob("*.py"))}


def _module_name(relative: str) -> str:
    return relative[:-3].replace("/", ".").removesuffix(".__init__")


def imported_modules(text: str, known: set[str]) -> set[str]:
    """The ``pipeline`` modules a source text imports (``from pipeline.a import b`` names ``pipeline.a.b`` when that
    is a module, else ``pipeline.a``)."""
    found = {match.group(1) for match in _IMPORT.finditer(text)}
    for match in _FROM.finditer(text):
        package = match.group(1)
        for item in match.group(2).strip("()").split(","):
            words = item.split("#")[0].split()
            candidate = f"{package}.{words[0]}" if words else package
            found.add(candidate if candidate in known else package)
    return found & known


def dependents(root: Path, changed: set[str]) -> set[str]:
    """``changed`` (relative paths) and every ``pipeline`` source that imports one of them, transitively."""
    paths = {_module_name(str(p.relative_to(root))): str(p.relative_to(root))
             for p in (root / "pipeline").rglob("*.py")}
    importers: dict[str, set[str]] = {name: set() for name in paths}
    known = set(paths)
    for name, relative in paths.items():
        for imported in imported_modules((root / relative).read_text(encoding="utf-8"), known):
            importers[imported].add(name)
    todo = [_module_name(c) for c in changed]
    seen = set(todo)
    while todo:
        for importer in importers.get(todo.pop(), ()):
            if importer not in seen:
                seen.add(importer)
                todo.append(importer)
    return {paths[name] for name in seen if name in paths}


def cache_files(root: Path, relative: str) -> list[Path]:
    """numba's index and data files of the kernels of one source file (``__pycache__/<stem>.<kernel>-….nbi/nbc``)."""
    source = root / relative
    folder = source.parent / "__pycache__"
    if not folder.is_dir():
        return []
    return [p for p in folder.iterdir() if p.name.startswith(f"{source.stem}.") and p.suffix in (".nbi", ".nbc")]


MEMORY_CAP_BYTES = 8 * 1024**3
"""Address space a mutant's pytest may take (``RLIMIT_AS``): a mutant that turns a loop endless while it appends
(sample P: scenario/runs.py ``s < total`` → ``!=``) grew 0.5 GB/min to 7.7 GB before it was stopped by hand, on a
24 GiB machine other jobs share. At the cap it fails with MemoryError, i.e. is killed, as a timeout would count it.
An unmutated list's pytest takes ~0.7 GB of address space."""


def cap_memory() -> None:
    """In the test process before it starts (``preexec_fn``): :data:`MEMORY_CAP_BYTES` of address space."""
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP_BYTES, MEMORY_CAP_BYTES))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pristine", type=Path, required=True, help="JSON of source hashes before the round")
    parser.add_argument("tests", nargs="+", help="pytest arguments (after --)")
    args = parser.parse_args(argv)
    root = Path.cwd()
    pristine = json.loads(args.pristine.read_text())
    now = source_hashes(root)
    changed = {path for path, digest in now.items() if pristine.get(path) != digest}
    stale = sorted(dependents(root, changed)) if changed else []
    aside = Path(tempfile.mkdtemp(prefix="mutant-caches-"))
    moved: list[tuple[Path, Path]] = []
    try:
        for relative in stale:
            for index, path in enumerate(cache_files(root, relative)):
                target = aside / f"{len(moved)}-{index}-{path.name}"
                shutil.move(str(path), target)
                moved.append((path, target))
        command = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *args.tests]
        return subprocess.run(command, check=False, preexec_fn=cap_memory).returncode
    finally:
        for relative in stale:  # what the mutant compiled, then the unmutated caches back
            for path in cache_files(root, relative):
                path.unlink(missing_ok=True)
        for original, target in moved:
            shutil.move(str(target), original)
        shutil.rmtree(aside, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
