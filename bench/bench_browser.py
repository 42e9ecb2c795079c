"""Change → preview, verdict, plots and Bode in headless Chromium, ``braking`` 60 s (issue 19 item 2).

    .venv/bin/python bench/bench_browser.py [--changes 10] [--duration 60] [--probe events|poll|both]
        [--screenshot FILE] [--profile]

For each kind of control (translation-x cutoff, its order, the CLIK Kp gain, the rig's transport delay) the
script types ``--changes`` new values into the box as a user does (select, type, a short pause, Enter) and
times, from the Enter, per change. By default (``--probe events``) the page times itself (:data:`RECORDER`): the
Enter's keydown, the DOM changes that show the PREVIEW and the result number, the Bode canvas' redraw, each to the
end of the second animation frame after it, and nothing polls the page meanwhile. ``--probe poll`` is the way
earlier stops timed it (Playwright polling ``document.body.innerText`` every frame and the Bode canvas encoded as
a PNG every 10 ms, on the page's main thread, the one that draws the result); ``--probe both`` alternates the two
in one process, which measures what the probes cost. Per change:

* **preview**: the verdict line shows the coarse pass's PREVIEW (:mod:`app.recompute`), then two animation
  frames: its plots came in the same batch as, and before, the verdict, and uPlot draws on the next frame (a
  pixel test is not used because a small change can leave a 60 s trace's pixels identical);
* **verdict**: the status line shows the new whole-run result number (the verdict line is updated with it);
* **plots**: the whole run's verdict, then two animation frames (as above);
* **Bode**: the filters' Bode magnitude canvas changed (cutoff and order only; analytic, drawn at the change);
* **page busy** (to the whole run's plots) and **preview page busy** (to the preview's): seconds the page's
  renderer main thread spent in tasks (:func:`page_task_seconds`), the browser's share — its CPU time plus, on
  a loaded machine, the time its running tasks waited for a core;
* **server**: the worker's compute time of that request, both passes (``Workbench.last_elapsed``), and its
  CPU time (**server CPU**, ``time.thread_time`` of the worker thread: the server's share, less sensitive to
  the other processes on a shared machine than a wall time); **preview server**: submit → the preview handed
  to the page (wall).

The pause between typing and Enter (:data:`PAUSE_S`) is a person's: viser's client sends the last keystroke at
most 50 ms late, and the page script waits for it only when Enter comes sooner (``app/page_script.py``).

It prints the median of each. The plots are measured where they are shown: the analysis panel, docked beside the
controls (the Bode folder is opened first). Timings on a shared machine vary with its load (the script prints
the load average): compare the server's share with the totals measured in the same run rather than across runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from test_browser import chromium_page, running_workbench, wait_for_result  # noqa: E402

from app.layout_view import ANALYSIS, HIDE_3D_STYLE, THREE_D  # noqa: E402
from pipeline.files.params import ParameterSet  # noqa: E402

PAUSE_S = 0.15
"""Seconds between the last keystroke and Enter."""
BODE = "accel path: magnitude"
"""Part of the filters' Bode magnitude plot's title."""
TWO_FRAMES = "() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))"
CANVAS_SIGNATURE = """title => {
    const plot = Array.from(document.querySelectorAll('.uplot')).find(p => (p.innerText || '').includes(title));
    if (!plot) return '';
    const canvas = plot.querySelector('canvas');
    const url = canvas.toDataURL();
    return url.length + ':' + url.slice(-400);
}"""


def type_value(page, label: str, value: str, nth: int = 0) -> float:  # noqa: ANN001
    """Type ``value`` into the box, pause, press Enter; → the time of the Enter (perf_counter)."""
    box = page.get_by_label(label, exact=True).nth(nth)
    box.click()
    box.press("Control+a")
    box.type(value)
    time.sleep(PAUSE_S)
    start = time.perf_counter()
    box.press("Enter")
    return start


PREVIEW_OR_RESULT = """n => {
    const preview = Array.from(document.querySelectorAll('.ww-verdict')).some(v => v.innerText.includes('PREVIEW'));
    const m = document.body.innerText.match(/result #(\\d+)/);
    return preview ? 'preview' : (m && +m[1] >= n ? 'result' : false);
}"""
"""Which came first after a change: the coarse pass's PREVIEW on the verdict line, or the whole run's result."""


class ServerClock:
    """The worker's side of each request, observed in this process: submit time, preview delivery time, the
    worker thread's CPU seconds for the request."""

    def __init__(self, app) -> None:  # noqa: ANN001
        self.submitted = self.previewed = 0.0
        self.cpu = 0.0
        submit, compute = app.worker.submit, app.worker.compute
        on_preview = getattr(app, "_on_preview", None)  # None: a tree without the coarse pass (a "before" run)

        def timed_submit(request):  # noqa: ANN001, ANN202
            self.submitted = time.perf_counter()
            return submit(request)

        def timed_compute(request):  # noqa: ANN001, ANN202
            cpu = time.thread_time()
            try:
                return compute(request)
            finally:
                self.cpu = time.thread_time() - cpu

        def timed_preview(*args):  # noqa: ANN002, ANN202
            on_preview(*args)
            self.previewed = time.perf_counter()

        app.worker.submit, app.worker.compute = timed_submit, timed_compute
        if on_preview is not None:
            app._on_preview = timed_preview  # noqa: SLF001


def signature(page, title: str) -> str:  # noqa: ANN001
    return page.evaluate(CANVAS_SIGNATURE, title)


COLUMNS = ("preview", "verdict", "plots", "bode", "server", "server CPU", "preview server", "page busy",
           "preview page busy")


def page_task_seconds(page) -> float:  # noqa: ANN001
    """Seconds the page's renderer main thread has spent in tasks so far (Chrome DevTools Protocol
    ``Performance.getMetrics`` "TaskDuration", wall time of its tasks): scripts, layout, painting, uPlot and the
    3-D view's software-rendered frames."""
    session = getattr(page, "_ww_cdp", None)
    if session is None:
        session = page.context.new_cdp_session(page)
        session.send("Performance.enable")
        page._ww_cdp = session  # noqa: SLF001 (our own attribute on the Page object)
    metrics = session.send("Performance.getMetrics")["metrics"]
    return float(next(m["value"] for m in metrics if m["name"] == "TaskDuration"))


def show_3d(page, app, shown: bool) -> None:  # noqa: ANN001
    """The 3-D view in the page (``shown``) or paused: the page layout "3-D" or "Analysis" (:mod:`app.layout_view`),
    or, on a tree without that switch, :data:`TOGGLE_3D`; then half a second for the page to settle."""
    layout = getattr(app.analysis, "layout", None)
    if layout is not None:
        with app.lock:
            layout.control.value = THREE_D if shown else ANALYSIS  # runs its callback: docks, shows or pauses
    else:
        page.evaluate(TOGGLE_3D, [not shown, HIDE_3D_STYLE])
    page.wait_for_timeout(500)


TOGGLE_3D = """([hide, css]) => {
    let style = document.getElementById('ww-bench-hide-3d');
    if (!style) {
        style = document.createElement('style');
        style.id = 'ww-bench-hide-3d';
        style.textContent = css;
        document.head.appendChild(style);
    }
    style.disabled = !hide;
}"""
"""Take the 3-D view out of the page (or put it back) with :data:`app.layout_view.HIDE_3D_STYLE`."""


RECORDER = """() => {
    if (window.__wwLatency) return;
    const rec = window.__wwLatency = {armed: false, target: 0, bodeTitle: '', enter: null, times: {}};
    const stamp = key => {
        if (rec.times[key] !== undefined) return;
        rec.times[key] = performance.now();
        requestAnimationFrame(() => requestAnimationFrame(() => { rec.times[key + ' painted'] = performance.now(); }));
    };
    document.addEventListener('keydown', event => {
        if (rec.armed && event.key === 'Enter' && rec.enter === null) rec.enter = event.timeStamp;
    }, true);
    new MutationObserver(records => {
        if (rec.enter === null) return;
        for (const record of records) {
            const element = record.target.nodeType === 1 ? record.target : record.target.parentElement;
            if (!element) continue;
            const text = element.textContent || '';
            if (text.includes('PREVIEW') && (element.closest('.ww-verdict') || element.querySelector('.ww-verdict')))
                stamp('preview');
            const match = text.match(/result #(\\d+)/);
            if (match && +match[1] >= rec.target) stamp('result');
        }
    }).observe(document.body, {subtree: true, childList: true, characterData: true});
    const clear = CanvasRenderingContext2D.prototype.clearRect;
    CanvasRenderingContext2D.prototype.clearRect = function (...args) {
        if (rec.enter !== null && rec.times.bode === undefined && rec.bodeTitle) {
            const title = (this.canvas.closest('.uplot') || {querySelector: () => null}).querySelector('.u-title');
            if (title && title.textContent.includes(rec.bodeTitle)) stamp('bode');
        }
        return clear.apply(this, args);
    };
}"""
"""The page's own clock for :func:`measure_events` (installed once): the Enter's ``keydown`` time stamp, the first
DOM change that shows the PREVIEW on the verdict line and the one that shows result #n on the status line (a
MutationObserver reads only the changed nodes' text), the first redraw of the Bode magnitude canvas (uPlot clears a
canvas before each draw: ``clearRect`` is wrapped), each followed by the end of the second animation frame after it
(painted). Nothing polls the page while a change is under way: the old probes (:func:`measure`, ``--probe poll``)
read ``document.body.innerText`` and encoded the Bode canvas as a PNG every 10 ms or every frame, on the same main
thread that draws the result."""
ARM = """([target, bodeTitle]) => {
    const rec = window.__wwLatency;
    Object.assign(rec, {armed: true, target, bodeTitle, enter: null, times: {}});
}"""
DONE = """([preview, bode]) => {
    const t = window.__wwLatency.times;
    return t['result painted'] !== undefined && (!bode || t['bode painted'] !== undefined) ? t : null;
}"""


def record_server(out: dict[str, list[float]], app, clock: ServerClock) -> None:  # noqa: ANN001
    """The server's share of the change just timed, once its request is done: wall, worker CPU, submit → preview."""
    assert app.wait(120)
    out["server"].append(float(app.last_elapsed or 0.0))
    out["server CPU"].append(clock.cpu)
    out["preview server"].append(clock.previewed - clock.submitted if clock.previewed else math.nan)


def measure_events(page, app, clock: ServerClock, label: str, values: list[str], nth: int = 0,  # noqa: ANN001
                   bode: bool = False, hide_3d: list[bool] | None = None) -> dict[str, list[float]]:
    """As :func:`measure`, timed by the page itself (:data:`RECORDER`): from the Enter's ``keydown`` to the frame
    after the PREVIEW, the whole result (verdict; plots: their data came in the same batch, before it) and the
    Bode's redraw. Python waits with one cheap read of the recorder every 50 ms."""
    page.evaluate(RECORDER)
    out: dict[str, list[float]] = {k: [] for k in COLUMNS}
    for index, value in enumerate(values):
        assert app.wait(120)
        if hide_3d is not None:
            show_3d(page, app, not hide_3d[index])
        page.evaluate(ARM, [app.results + 1, BODE if bode else ""])
        clock.previewed = 0.0
        page_cpu = page_task_seconds(page)
        type_value(page, label, value, nth)
        times = page.wait_for_function(DONE, arg=[True, bode], polling=50, timeout=120_000).json_value()
        enter = page.evaluate("() => window.__wwLatency.enter")
        since = {key: (stamp - enter) / 1000.0 for key, stamp in times.items()}
        out["preview"].append(since.get("preview painted", math.nan))
        out["preview page busy"].append(math.nan)
        out["verdict"].append(since["result"])
        out["plots"].append(since["result painted"])
        if bode:
            out["bode"].append(since["bode painted"])
        out["page busy"].append(page_task_seconds(page) - page_cpu)
        record_server(out, app, clock)
    return out


def measure(page, app, clock: ServerClock, label: str, values: list[str], nth: int = 0,  # noqa: ANN001
            bode: bool = False, hide_3d: list[bool] | None = None) -> dict[str, list[float]]:
    """Per change: seconds from Enter to the preview (+ its plots), the verdict, the redrawn plots, the redrawn
    Bode; the server's share (wall and CPU of the worker, submit → preview). With ``hide_3d`` (one flag per
    change), the 3-D view is paused (or shown) before that change (:func:`show_3d`)."""
    out: dict[str, list[float]] = {k: [] for k in COLUMNS}
    for index, value in enumerate(values):
        assert app.wait(120)
        if hide_3d is not None:
            show_3d(page, app, not hide_3d[index])
        target = app.results + 1
        before_bode = signature(page, BODE)
        clock.previewed = 0.0
        page_cpu = page_task_seconds(page)
        start = type_value(page, label, value, nth)
        if bode:
            page.wait_for_function(f"() => ({CANVAS_SIGNATURE})({BODE!r}) !== {before_bode!r}", polling=10)
            out["bode"].append(time.perf_counter() - start)
        first = page.wait_for_function(PREVIEW_OR_RESULT, arg=target, polling=10, timeout=120_000).json_value()
        if first == "preview":  # else the whole run came before a poll saw its preview (NaN: not in the median)
            page.evaluate(TWO_FRAMES)
            out["preview"].append(time.perf_counter() - start)
            out["preview page busy"].append(page_task_seconds(page) - page_cpu)
        else:
            out["preview"].append(math.nan)
            out["preview page busy"].append(math.nan)
        wait_for_result(page, target, timeout_ms=120_000)
        out["verdict"].append(time.perf_counter() - start)
        page.evaluate(TWO_FRAMES)  # the plots' data came before the status line (one batch): drawn by then
        out["plots"].append(time.perf_counter() - start)
        out["page busy"].append(page_task_seconds(page) - page_cpu)
        record_server(out, app, clock)
    return out


REBUILT = """() => {
    const rebuilt = [];
    for (const point of Object.values((window.__viserTestpoints || {}).uplots || {})) {
        if (!point.chart.__wwSeen) rebuilt.push((point.chart.root.querySelector('.u-title') || {}).innerText || '?');
        point.chart.__wwSeen = 1;
    }
    return rebuilt;
}"""
"""Titles of the uPlot charts the page built since the last call (viser's client builds a new chart when a chart's
options change, and only sets the data when the data alone change)."""
TRACE_CATEGORIES = "devtools.timeline,disabled-by-default-devtools.timeline,v8.execute,blink,gpu,cc,viz"
SPLIT = {
    "scripting": ("FunctionCall", "EvaluateScript", "RunMicrotasks", "TimerFire", "FireAnimationFrame"),
    "layout, style": ("Layout", "UpdateLayoutTree", "RecalculateStyles"),
    "paint, composite": ("Paint", "PaintImage", "LayerTreeHost::DoUpdateLayers", "Commit", "UpdateLayer"),
    "WebGL readback": ("GLES2::ReadPixels",),
}
"""Renderer main-thread trace events summed per kind (events nest: a kind's sum is its time, kinds overlap)."""


def message_bytes(message) -> int:  # noqa: ANN001
    """Bytes of one viser message as it goes on the wire (msgpack body + its arrays, before zstd)."""
    import msgspec

    buffers: list = []
    return len(msgspec.msgpack.encode(message.as_serializable_dict(buffers))) + sum(b.nbytes for b in buffers)


def traced(page, cdp, action) -> dict[str, float]:  # noqa: ANN001
    """Run ``action()`` under a Chrome trace → milliseconds of the renderer main thread per :data:`SPLIT` kind."""
    import json

    done: list = []
    cdp.on("Tracing.tracingComplete", done.append)
    cdp.send("Tracing.start", {"categories": TRACE_CATEGORIES, "transferMode": "ReturnAsStream"})
    action()
    cdp.send("Tracing.end")
    while not done:
        page.wait_for_timeout(50)  # Playwright delivers CDP events while it runs a call, not during time.sleep
    text, handle = "", done[-1]["stream"]
    while True:
        chunk = cdp.send("IO.read", {"handle": handle})
        text += chunk["data"]
        if chunk.get("eof"):
            break
    cdp.send("IO.close", {"handle": handle})
    events = json.loads(text)
    events = events["traceEvents"] if isinstance(events, dict) else events
    main = {(e["pid"], e["tid"]) for e in events
            if e.get("name") == "thread_name" and e.get("args", {}).get("name") == "CrRendererMain"}
    busy: dict[str, float] = {}
    for event in events:
        if (event.get("pid"), event.get("tid")) in main and event.get("ph") == "X" and "dur" in event:
            busy[event["name"]] = busy.get(event["name"], 0.0) + event["dur"] / 1000.0
    split = {kind: sum(busy.get(name, 0.0) for name in names) for kind, names in SPLIT.items()}
    split["all tasks"] = busy.get("RunTask", 0.0)
    return split


def profile(page, app, changes: list[tuple[str, str]]) -> None:  # noqa: ANN001
    """Per change (issue 19 item 2, "find what the page spends its second on"): the messages the server queues for
    it by kind and their bytes, the charts the page rebuilds, and the page's main thread split by kind (a trace)."""
    import collections

    server = app.server._websock_server  # noqa: SLF001 (viser's queue: the bench counts what it sends)
    queue = server.queue_message
    counts: collections.Counter = collections.Counter()
    sizes: collections.Counter = collections.Counter()

    def counted(message):  # noqa: ANN001, ANN202
        kind = type(message).__name__
        if kind == "GuiUpdateMessage":
            kind = "GUI " + ",".join(sorted(message.updates))
        counts[kind] += 1
        sizes[kind] += message_bytes(message)
        return queue(message)

    server.queue_message = counted
    cdp = page.context.new_cdp_session(page)
    page.evaluate(REBUILT)
    for label, value in changes:
        assert app.wait(120)
        page.wait_for_timeout(1000)
        counts.clear()
        sizes.clear()
        target = app.results + 1

        def change(label: str = label, value: str = value, target: int = target) -> None:
            type_value(page, label, value)
            wait_for_result(page, target, timeout_ms=120_000)
            page.evaluate(TWO_FRAMES)

        split = traced(page, cdp, change)
        rebuilt = page.evaluate(REBUILT)
        print(f"\n{label} → {value}: {sum(counts.values())} messages, {sum(sizes.values()) / 1e6:.2f} MB; "
              f"{len(rebuilt)} charts rebuilt ({', '.join(r.split(' — ')[0].split(':')[0] for r in rebuilt)})")
        print("  " + "; ".join(f"{k} ×{n} {sizes[k] / 1e3:.0f} kB" for k, n in counts.most_common(8)))
        print("  page main thread (ms): " + ", ".join(f"{k} {v:.0f}" for k, v in split.items()))
    server.queue_message = queue


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--changes", type=int, default=10)
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of braking (default 60)")
    parser.add_argument("--screenshot", help="save a screenshot of the analysis layout here")
    parser.add_argument("--layout", choices=("analysis", "3-d"), default="analysis",
                        help="the page layout to measure in (app.layout_view; default: Analysis, the 3-D view paused)")
    parser.add_argument("--compare-3d", action="store_true",
                        help="the 3-D view's share: 2 × --changes per control, in pairs 3-D, 3-D, Analysis, Analysis, "
                             "… (the page layout; on a tree without it, app.layout_view.HIDE_3D_STYLE), so both see "
                             "the same values and the same load; one row per control and state")
    parser.add_argument("--probe", choices=("events", "poll", "both"), default="events",
                        help="how a change is timed: events (default: the page's own clock, nothing polls the page "
                             "meanwhile, measure_events), poll (the old probes: document.body.innerText and the "
                             "Bode canvas as PNG read every 10 ms or frame, measure), or both, alternating change by "
                             "change in this process (one row per control and probe: what the probes cost)")
    parser.add_argument("--profile", action="store_true",
                        help="instead of the timings: per change, the messages and bytes sent, the charts the page "
                             "rebuilds and a trace of its main thread (scripting, layout, paint, WebGL readback)")
    args = parser.parse_args()
    defaults = ParameterSet()
    params = dataclasses.replace(
        defaults, scenario=dataclasses.replace(defaults.scenario, name="braking", duration=args.duration),
        rig=dataclasses.replace(defaults.rig, model="second_order"))
    n = args.changes
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        with running_workbench(Path(tmp), params) as (app, port), chromium_page(port) as page:
            clock = ServerClock(app)
            if args.layout == "3-d":
                show_3d(page, app, True)
            page.get_by_text("Bode: washout blocks and accel path").click()
            page.get_by_text("CLIK", exact=True).first.click()
            page.get_by_text("Rig (real robot)").first.click()
            if args.screenshot:
                page.screenshot(path=args.screenshot, timeout=180_000)
            if args.profile:
                profile(page, app, [("cutoff (Hz)", "0.6"), ("cutoff (Hz)", "1.0"), ("Kp position gain (1/s)", "90"),
                                    ("transport delay (ms)", "25")])
                return
            plan: list[tuple[str, str, list[str], bool]] = [
                ("cutoff", "cutoff (Hz)", ["0.6", "1.0"], True), ("order", "order", ["3", "2"], True),
                ("CLIK gain", "Kp position gain (1/s)", ["90", "100"], False),
                ("rig delay", "transport delay (ms)", ["20", "25"], False)]
            kinds: dict[str, dict[str, list[float]]] = {}
            timer = measure if args.probe == "poll" else measure_events
            for kind, label, pair, bode in plan:
                if args.probe == "both":
                    probes = {"events": measure_events, "poll": measure}
                    for probe in probes:
                        kinds[f"{kind}, {probe}"] = {k: [] for k in COLUMNS}
                    for i in range(2 * n):  # pairs of changes by each probe in turn: the same load and values
                        probe = ("events", "poll")[(i // 2) % 2]
                        times = probes[probe](page, app, clock, label, [pair[i % 2]], bode=bode)
                        for k, v in times.items():
                            kinds[f"{kind}, {probe}"][k] += v
                    continue
                if not args.compare_3d:
                    kinds[kind] = timer(page, app, clock, label, [pair[i % 2] for i in range(n)], bode=bode)
                    continue
                hidden = [(i // 2) % 2 == 1 for i in range(2 * n)]
                times = timer(page, app, clock, label, [pair[i % 2] for i in range(2 * n)], bode=bode,
                              hide_3d=hidden)
                for state in (False, True):
                    kinds[f"{kind}, 3-D {'hidden' if state else 'shown'}"] = {
                        k: [v for v, h in zip(times[k], hidden, strict=False) if h == state] for k in times}
    columns = tuple(c.replace("bode", "Bode") for c in COLUMNS)
    print(f"braking {args.duration:g} s, {n} changes per kind, medians in ms, load average "
          f"{' '.join(f'{x:.1f}' for x in load)} → {' '.join(f'{x:.1f}' for x in os.getloadavg())} "
          "(shared machine: see the docstring)")
    width = max(len(kind) for kind in kinds)
    print(f"{'control':<{width}} " + " ".join(f"{c:>9}" if len(c) <= 9 else c for c in columns))
    for kind, times in kinds.items():
        cells = []
        for column in columns:
            seen = [v for v in times[column.replace("Bode", "bode")] if not math.isnan(v)]
            cells.append(f"{1000 * statistics.median(seen):{max(9, len(column))}.0f}" if seen
                         else f"{'–':>{max(9, len(column))}}")
        print(f"{kind:<{width}} " + " ".join(cells))


if __name__ == "__main__":
    main()
