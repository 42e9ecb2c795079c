"""Median latency of slider change → plots updated in headless Chromium, default scenario, 10 changes.

    .venv/bin/python bench/bench_browser.py [--changes 10] [--screenshot FILE]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from test_browser import chromium_page, measure_latency, running_workbench  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--changes", type=int, default=10)
    parser.add_argument("--screenshot", help="save a screenshot of the default view here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        with running_workbench(Path(tmp)) as (app, port), chromium_page(port) as page:
            if args.screenshot:
                page.get_by_role("tab", name="Plots").click()
                page.wait_for_selector(".uplot canvas")
                page.wait_for_timeout(1000)
                page.screenshot(path=args.screenshot)
                page.get_by_role("tab", name="Tune").click()
            latencies = measure_latency(page, app, args.changes)
    ms = [1000 * x for x in latencies]
    print("latencies (ms):", " ".join(f"{x:.0f}" for x in ms))
    print(f"median slider → plots latency over {len(ms)} changes: {statistics.median(ms):.0f} ms")


if __name__ == "__main__":
    main()
