"""The workbench in Debian's Chromium (Playwright, sync API), as a test engineer meets it (issue 14).

Helpers here are reused by ``bench/bench_browser.py`` (change → preview, verdict, plots latency) and
the typed-numbers test at the end; the tests of this module share one workbench, one Chromium and one page
(:func:`shared_workbench`), the parameters reset before each test.

Cutoffs are Mantine number inputs labelled "cutoff (Hz)" (``label[for=id]``): typing sets the value in Hz, and
↑/↓ on the focused box step it by 0.01 Hz. A result is on screen when the status line shows its number
("result #N"): the worker assigns the plots' data before it updates that line, and viser delivers messages in
order. Every wait below waits for a condition (page text, server state), never for a fixed time.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import viser
from playwright.sync_api import TimeoutError as PlaywrightTimeout

from app import plots, rig_plots
from app.analysis_view import JOINTS_FOLDER, SIGNALS_FOLDER
from app.layout_view import ANALYSIS, LAYOUT_LABEL, THREE_D
from app.open_folders import REPORT_LABEL
from app.workbench import Workbench, build_workbench
from pipeline.files.params import ParameterSet, params_to_dict

CHROMIUM = "/usr/bin/chromium"
PAGE_TIMEOUT_MS = 120_000
"""Every Playwright wait (a condition, not a sleep) may take this long: the 30 s default timed out on a loaded
2-core machine (screenshots, clicks while the pipeline and other browsers run)."""
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
]
CUTOFF_LABEL = "cutoff (Hz)"  # first one: translation x cutoff


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextmanager
def running_workbench(sessions_dir: Path, params: ParameterSet | None = None) -> Iterator[tuple[Workbench, int]]:
    """A workbench on a free port (viser serves from its own thread), fully computed."""
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    app = build_workbench(server, params, sessions_dir=sessions_dir)
    try:
        assert app.wait(120) and app.result is not None, app.status.content
        yield app, port
    finally:
        app.close()
        server.stop()


@contextmanager
def chromium() -> Iterator:
    """Debian's Chromium, headless (one per test module: launching it is seconds on a loaded machine)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


def open_page(browser, port: int):  # noqa: ANN001, ANN201
    """A new page of ``browser`` on the workbench, with the 3-D canvas up and the current result shown."""
    page = browser.new_page(viewport={"width": 1600, "height": 1000})
    page.set_default_timeout(PAGE_TIMEOUT_MS)
    page.goto(f"http://127.0.0.1:{port}/")
    page.wait_for_selector("canvas", timeout=60_000)
    wait_for_result(page, 1)
    dismiss_webgl_notice(page)
    return page


@contextmanager
def chromium_page(port: int) -> Iterator:
    """A headless Chromium page on the workbench, with the 3-D canvas up and the first result shown."""
    with chromium() as browser:
        yield open_page(browser, port)


@pytest.fixture(scope="module")
def shared_workbench(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Workbench, int, object]]:
    """One workbench (``SHORT``), one Chromium and one page for all the browser tests of a module
    (:func:`workbench_page` resets the state before each test). A server, its first recompute, a browser launch
    and a page load cost 5–10 s of Chromium CPU each on the 2-core machine (the page alone builds ~7 700 DOM
    nodes and 21 charts), so the page is opened once, not once per test."""
    with running_workbench(tmp_path_factory.mktemp("sessions"), SHORT) as (app, port), chromium() as browser:
        yield app, port, open_page(browser, port)


@pytest.fixture
def workbench_page(shared_workbench: tuple[Workbench, int, object]) -> Iterator[contextlib.AbstractContextManager]:
    """``with workbench_page as (app, port, page):`` the module's workbench with every parameter back at
    ``SHORT`` and the module's page on the Tune and Plots tabs, showing the current result. A test that needs a
    folder in a given state (open or closed) sets it itself: the page keeps what the previous test left."""
    app, port, page = shared_workbench
    assert app.wait(120)
    if app.state != params_to_dict(SHORT) or app.refused:
        app.set_params(SHORT)
        assert app.wait(120) and app.result is not None and app.result.params == SHORT, app.status.content
    for tab in ("Tune", "Plots"):  # the control panel's first tab and the analysis panel's
        page.get_by_role("tab", name=tab).click()
    wait_for_result(page, app.results)
    yield contextlib.nullcontext((app, port, page))


def dismiss_webgl_notice(page) -> None:  # noqa: ANN001
    """Close viser's "Software WebGL rendering detected" notice (it stays until closed, and headless Chromium
    always renders in software): it sits over the top left of the 3-D view, where the analysis panel's tab is."""
    with contextlib.suppress(Exception):  # the notice may not come at all (hardware WebGL)
        page.wait_for_function("""() => {
            const roots = Array.from(document.querySelectorAll('.mantine-Notifications-root [class*=Notification]'));
            const notice = roots.find(n => (n.innerText || '').includes('Software WebGL') && n.querySelector('button'));
            if (notice) notice.querySelector('button').click();
            return !(document.body.innerText || '').includes('Software WebGL');
        }""", timeout=30_000, polling=500)


def page_text(page) -> str:  # noqa: ANN001
    return page.evaluate("() => document.body.innerText")


def wait_for_result(page, number: int, timeout_ms: float = 60_000) -> None:  # noqa: ANN001
    """Wait until the status line shows result #``number`` or later."""
    page.wait_for_function(
        """n => { const m = document.body.innerText.match(/result #(\\d+)/); return m && +m[1] >= n; }""",
        arg=number,
        timeout=timeout_ms,
    )


def cutoff_box(page):  # noqa: ANN001, ANN201
    return page.get_by_label(CUTOFF_LABEL, exact=True).first


def press_cutoff(page, key: str = "ArrowRight", times: int = 1) -> None:  # noqa: ANN001
    """Step the translation-x cutoff by 0.01 Hz per ``times`` (Right/Up raise it, Left/Down lower it): the box is
    typed text now (app/number_field.py), so the new value is typed and applied with Enter."""
    box = cutoff_box(page)
    sign = 1 if key in ("ArrowRight", "ArrowUp") else -1
    value = round(float(box.input_value()) + sign * 0.01 * times, 6)
    box.click()
    box.press("Control+a")
    box.type(f"{value:g}")
    box.press("Enter")


def type_cutoff(page, text: str, leave: str = "Tab") -> None:  # noqa: ANN001
    """Type ``text`` into the translation-x cutoff box as a user does (select all, type, leave the box or
    press Enter)."""
    box = cutoff_box(page)
    box.click()
    box.press("Control+a")
    box.type(text)
    box.press(leave)


def verdict_text(page) -> str:  # noqa: ANN001
    """The status and verdict lines (the text above the tabs)."""
    return page_text(page).split("Tune")[0]


def wait_until(condition, timeout: float = 60.0) -> None:  # noqa: ANN001
    """Poll a server-side condition (the worker runs in this process) until it holds."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "condition not reached in time"
        time.sleep(0.05)


SHORT = dataclasses.replace(ParameterSet(), scenario=dataclasses.replace(ParameterSet().scenario, duration=20.0))
"""20 s of ``braking``: the browser tests exercise the GUI, not the pipeline's speed."""

needs_chromium = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} not installed (make chromium)")


@needs_chromium
def test_cutoff_in_hz_invalid_input_and_two_browsers(workbench_page, tmp_path: Path) -> None:  # noqa: ANN001
    """Points 1 and 2 of issue 14: a cutoff typed in Hz round-trips; an out-of-range value is refused in words,
    never shows PASS and disables export; a second browser sees the shared state."""
    with workbench_page as (app, port, page):
        assert page.locator("canvas").count() >= 1
        assert cutoff_box(page).input_value() == "0.8"  # Hz, not log10
        page.screenshot(path=str(tmp_path / "1-start.png"))
        target = app.results + 1
        type_cutoff(page, "1.5")
        wait_for_result(page, target)
        wait_until(lambda: app.wait(0.1) and app.result.params.accel_washout.translation_x.cutoff_hz == 1.5)
        assert cutoff_box(page).input_value() == "1.5"  # what was typed stays what is shown and computed
        wait_for_result(page, app.results)
        assert "PASS" in verdict_text(page) or "FAIL" in verdict_text(page)

        type_cutoff(page, "100")  # outside 0.01–20 Hz: refused in words, not clamped
        page.wait_for_function("() => document.body.innerText.includes('NOT COMPUTED')", timeout=30_000)
        assert "Translation x cutoff 100 Hz is outside 0.01–20 Hz" in page_text(page)
        assert "PASS" not in verdict_text(page)
        # only the committed text counts (issue 19 item 1): "1" and "10" on the way were never applied, and the
        # refused 100 Hz is neither applied nor clamped to the 20 Hz end
        assert app.state["accel_washout"]["translation_x"]["cutoff_hz"] == 1.5
        assert cutoff_box(page).input_value() == "100"  # not silently clamped
        page.get_by_role("tab", name="Results").click()
        export = page.get_by_role("button", name="Export validated parameter set")
        assert export.is_disabled() and page.get_by_role("button", name="Download session file (.json)").is_disabled()
        page.screenshot(path=str(tmp_path / "2-refused.png"))
        page.get_by_role("tab", name="Tune").click()

        target = app.results + 1
        type_cutoff(page, "0.8")
        wait_for_result(page, target)
        page.wait_for_function("() => !document.body.innerText.includes('NOT COMPUTED')", timeout=30_000)

        second = page.context.browser.new_page()  # a second browser on the same shared state
        second.set_default_timeout(PAGE_TIMEOUT_MS)
        second.goto(f"http://127.0.0.1:{port}/")
        wait_for_result(second, app.results)
        target = app.results + 1
        press_cutoff(second, "ArrowLeft")
        wait_for_result(page, target)  # the first browser sees the second one's result
        second.close()


@needs_chromium
def test_limits_sessions_and_camera(workbench_page, tmp_path: Path) -> None:  # noqa: ANN001
    """Points 3, 6 and 7 of issue 14: joint acceleration is shown with its limit; a session downloads and
    uploads through the browser; a robot switch reframes the camera."""
    import json

    with workbench_page as (app, port, page):
        page.get_by_role("tab", name="Plots").click()
        page.get_by_text("Joints vs limits").click()
        page.wait_for_function("() => document.body.innerText.includes('acceleration (|q̈| / limit)')", timeout=30_000)
        page.get_by_role("tab", name="Results").click()
        assert "peak acceleration" in page_text(page)
        page.screenshot(path=str(tmp_path / "3-results.png"))

        name_box = page.get_by_label("session name", exact=True)  # labelled by app/page_script.py (issue 19)
        name_box.fill("Ärger 2")
        name_box.press("Tab")
        wait_until(lambda: app.sessions.session_name.value == "Ärger 2")
        with page.expect_download() as info:
            page.get_by_role("button", name="Download session file (.json)").click()
        download = info.value
        assert download.suggested_filename in ("Ärger_2.json", "Ärger_2.draft.json")
        saved = tmp_path / download.suggested_filename
        download.save_as(saved)
        session = json.loads(saved.read_text(encoding="utf-8"))
        assert session["params"] == app.state

        page.get_by_role("tab", name="Tune").click()
        target = app.results + 1
        type_cutoff(page, "1.2")
        wait_for_result(page, target)
        assert app.state != session["params"]
        target = app.results + 1
        page.get_by_role("tab", name="Results").click()
        page.locator('input[type="file"][accept=".json"]').set_input_files(str(saved))
        wait_until(lambda: app.state == session["params"])
        wait_for_result(page, target)
        page.get_by_role("tab", name="Tune").click()
        page.wait_for_function("() => true")
        assert cutoff_box(page).input_value() == "0.8"  # the uploaded session's value is back on the control

        wait_until(lambda: len(app.server.get_clients()) == 1)  # the module's earlier pages have left
        client = next(iter(app.server.get_clients().values()))
        first, reframes = app.view.camera, app.view.reframes
        wait_until(lambda: np.allclose(client.camera.position, first[0], atol=1e-3))
        page.screenshot(path=str(tmp_path / "4-smart_six.png"))
        page.get_by_label("robot", exact=True).click()
        page.get_by_role("option", name="ur5", exact=True).click()
        wait_until(lambda: app.wait(0.1) and app.result.robot.spec.name == "ur5", timeout=120)
        second = app.view.camera
        assert app.view.reframes == reframes + 1 and not np.allclose(second[0], first[0])
        wait_until(lambda: np.allclose(client.camera.position, second[0], atol=1e-3))  # the browser moved
        wait_for_result(page, app.results)
        page.screenshot(path=str(tmp_path / "5-ur5.png"))
        # arrow keys in a typed box leave the camera alone (viser ignores camera keys in <input> elements)
        for _ in range(3):
            cutoff_box(page).press("ArrowUp")
        target = app.results + 1
        press_cutoff(page, "ArrowUp", times=3)
        wait_for_result(page, target)
        wait_until(lambda: app.wait(0.1) and app.state["accel_washout"]["translation_x"]["cutoff_hz"] == 0.83)
        assert np.allclose(client.camera.position, second[0], atol=1e-3)
        assert (tmp_path / "5-ur5.png").stat().st_size > 10_000


@needs_chromium
def test_rig_panel_is_shown_and_a_typed_delay_round_trips(workbench_page, tmp_path: Path) -> None:  # noqa: ANN001
    """Issue 9 item 7: the rig panel shows the robot default in words; a delay typed in ms under the second-order
    model is what is stored (in s) and computed, and stays what the box shows."""
    with workbench_page as (app, port, page):
        page.get_by_text("Rig (real robot)").click()
        page.wait_for_function("() => document.body.innerText.includes('robot default for the Comau SMART SiX')",
                               timeout=30_000)
        assert not page.get_by_label("transport delay (ms)", exact=True).is_visible()  # unused: hidden
        page.get_by_label("rig model", exact=True).click()
        page.get_by_role("option", name="second order (typed below)", exact=True).click()
        delay = page.get_by_label("transport delay (ms)", exact=True)
        delay.wait_for(state="visible", timeout=30_000)
        target = app.results + 1
        delay.click()
        delay.press("Control+a")
        delay.type("20")
        delay.press("Tab")
        wait_until(lambda: app.state["rig"]["delay"] == 0.02)
        wait_for_result(page, target)
        wait_until(lambda: app.wait(0.1) and app.result.params.rig.delay == 0.02)
        assert delay.input_value() == "20"
        page.screenshot(path=str(tmp_path / "6-rig-panel.png"))


CHART_COLUMN = """([title, column]) => {
    const point = Object.values((window.__viserTestpoints || {}).uplots || {})
        .find(p => (p.chart.root.querySelector('.u-title') || {}).textContent === title);
    return point && point.chart.data[column] ? Array.from(point.chart.data[column]) : null;
}"""
"""One data column of the page's uPlot chart titled ``title`` (null if the page has no such chart or data)."""


@needs_chromium
def test_a_closed_folder_gets_no_plot_data_until_it_is_opened(workbench_page) -> None:  # noqa: ANN001
    """Issue 19 (plots only where visible): the page script reports the open folders; on a change the joints'
    plot, in a closed folder, gets no data while the open signal plots do, and opening the folder sends it the
    current result, which the page's chart then holds."""
    with workbench_page as (app, port, page):
        view, joints = app.analysis, app.analysis.joint_pos_plot
        title = "position (±1 = limit)"
        if view.open_folders.is_open(JOINTS_FOLDER):  # an earlier test on this page left it open
            page.get_by_text(JOINTS_FOLDER, exact=True).click()
        wait_until(lambda: not view.open_folders.is_open(JOINTS_FOLDER))  # this page has reported (folder closed)
        assert view.open_folders.is_open("Signals: reproduced vs reference")
        report = page.get_by_text(REPORT_LABEL, exact=True)
        assert report.count() == 1 and not report.is_visible()  # the report control is on the page, its row hidden
        stale, signals = joints.data, view.channel_plots[0].data
        target = app.results + 1
        press_cutoff(page, times=10)
        wait_for_result(page, target)
        assert app.wait(60) and app.result is not None
        assert view.channel_plots[0].data is not signals  # open: redrawn
        assert joints.data is stale  # closed: nothing assigned, so no message
        page.get_by_text(JOINTS_FOLDER, exact=True).click()
        wait_until(lambda: joints.data is not stale, timeout=30.0)
        q, _, _ = rig_plots.judged_joints(app.result)
        robot = app.result.robot
        expected, _ = plots.joint_position_data(app.result.clik.t, q, robot.q_min, robot.q_max, robot.joint_names)
        np.testing.assert_allclose(joints.data[1], expected[1])
        assert not np.allclose(np.asarray(stale[1]), expected[1])  # the change moved the joints: stale differs
        page.wait_for_function(f"() => {{ const c = ({CHART_COLUMN})([{title!r}, 1]); "
                               f"return c && c.length === {len(expected[1])}; }}", timeout=30_000)
        shown = np.array(page.evaluate(CHART_COLUMN, [title, 1]), dtype=float)
        np.testing.assert_allclose(shown, expected[1], rtol=1e-5, atol=1e-9)
        # the signal plots are gated the same way: closed, a change sends them nothing; opened, the current result
        signal = view.channel_plots[0]
        page.get_by_text(SIGNALS_FOLDER, exact=True).click()
        wait_until(lambda: not view.open_folders.is_open(SIGNALS_FOLDER))
        stale, target = signal.data, app.results + 1
        press_cutoff(page, "ArrowLeft", times=10)
        wait_for_result(page, target)
        assert app.wait(60) and app.result is not None
        assert signal.data is stale
        page.get_by_text(SIGNALS_FOLDER, exact=True).click()
        wait_until(lambda: signal.data is not stale, timeout=30.0)
        expected, _ = rig_plots.channel_data(app.result.clik.t, app.result, 0, app.units.choice)
        for column in range(len(expected)):  # the current result's traces (the page's data has the cursor last)
            np.testing.assert_allclose(signal.data[column], expected[column])
        assert not np.allclose(np.asarray(stale[2]), expected[2])  # the change moved the on-rig trace


UNLABELLED_INPUTS = """() => Array.from(document.querySelectorAll('input:not([type=hidden]), textarea'))
    .filter(i => i.offsetParent !== null && i.type !== 'file')
    .filter(i => !(i.labels && i.labels.length) && !i.getAttribute('aria-labelledby') && !i.getAttribute('aria-label'))
    .map(i => i.outerHTML.slice(0, 120))"""


def cutoff_of(params: ParameterSet) -> float:
    return params.accel_washout.translation_x.cutoff_hz


@needs_chromium
def test_typed_numbers_are_computed_exactly_or_refused_in_words(workbench_page, tmp_path: Path) -> None:  # noqa: ANN001
    """Issue 19 in real Chromium: the value typed is the value computed (item 1), refusals next to the control and
    on every page (items 4, 5), every input labelled (item 9).

    The oracle for "what was computed" is the ParameterSet the worker was actually handed (``app.worker.submit``
    is wrapped to record it, and restored after) and the params of the result shown — never the box's own text.
    """
    with workbench_page as (app, port, page):
        # item 3: the signal plots are ≥ 900 px wide beside the controls, each error on its own axis; item 5: no
        # internal name, module path, command-line flag or server path on the page
        page.wait_for_selector(".uplot canvas")
        widths = page.evaluate("() => Array.from(document.querySelectorAll('.uplot')).slice(0, 6)"
                               ".map(e => e.getBoundingClientRect().width)")
        assert len(widths) == 6 and min(widths) >= 900, widths
        text = page.evaluate("() => document.body.innerText")
        assert "error on the rig (m/s²)" in text and "--" not in text.split("Signals")[-1][:2000]  # legends: names
        for internal in ("robot_default", "pipeline/", "--format", "--scenario", str(app.sessions_dir.resolve())):
            assert internal not in text, internal

        submitted: list[ParameterSet] = []
        submit = app.worker.submit
        app.worker.submit = lambda request: (submitted.append(request[0]), submit(request))[1]  # type: ignore
        try:
            typed_numbers_in_chromium(app, page, submitted, tmp_path)
        finally:
            app.worker.submit = submit


def typed_numbers_in_chromium(app: Workbench, page, submitted: list[ParameterSet], tmp_path: Path) -> None:  # noqa: ANN001
    """The typed-numbers test's steps on ``page`` (every commit recorded in ``submitted``)."""
    # "0.647" is computed as 0.647: no keystroke on the way ("0", "0.6", "0.64") is ever computed
    target = app.results + 1
    type_cutoff(page, "0.647", leave="Enter")
    wait_for_result(page, target)
    wait_until(lambda: app.wait(0.1) and cutoff_of(app.result.params) == 0.647)
    assert [cutoff_of(p) for p in submitted] == [0.647]
    assert cutoff_box(page).input_value() == "0.647"
    assert '"cutoff_hz": 0.647' in app.sessions.session_file("typed")[1].decode()

    # "-0.5" is refused next to the box (every page), the last valid value stays computed; the second page,
    # opened once here (a page load costs seconds), is the other browser of item 4 below too
    other = page.context.browser.new_page()
    other.set_default_timeout(120_000)
    other.goto(page.url)
    wait_for_result(other, app.results)
    done = app.results
    type_cutoff(page, "-0.5")  # leaving the box (Tab) commits too
    page.get_by_text("Translation x cutoff -0.5 Hz is outside 0.01–20 Hz").first.wait_for()
    other.get_by_text("Translation x cutoff -0.5 Hz is outside 0.01–20 Hz").first.wait_for()  # item 4
    assert "NOT COMPUTED" in page.evaluate("() => document.body.innerText").split("Tune")[0]
    assert app.results == done and [cutoff_of(p) for p in submitted] == [0.647]
    assert app.state["accel_washout"]["translation_x"]["cutoff_hz"] == 0.647
    assert cutoff_box(page).input_value() == "-0.5"  # what was typed stays visible beside its refusal

    # "abc" is refused in words, not blanked
    type_cutoff(page, "abc", leave="Enter")
    page.get_by_text("Translation x cutoff: “abc” is not a number").first.wait_for()
    assert cutoff_box(page).input_value() == "abc" and [cutoff_of(p) for p in submitted] == [0.647]

    # "1e9" s of duration: every character kept, refused (0–86,400 s), nothing computed
    duration = page.get_by_label("duration (s, 0 = whole run)", exact=True)
    duration.click()
    duration.press("Control+a")
    duration.type("1e9")
    duration.press("Enter")
    page.get_by_text("duration 1,000,000,000 s is outside 0–86,400 s").first.wait_for()
    assert duration.input_value() == "1e9" and len(submitted) == 1

    # fixing both applies both, in one recompute
    target = app.results + 1
    duration.click()
    duration.press("Control+a")
    duration.type("20")
    duration.press("Enter")
    # the duration's commit reaches the server before the next box is typed in: viser's client sends at most
    # one message per 50 ms and keeps only the latest, across all controls, so text typed into a second box
    # within ~80 ms of Enter in the first can replace the first box's commit on the way (a known limit of
    # viser 1.1.1's client, README "Typed numbers"); a person moving to the next box takes longer
    page.wait_for_function("() => !document.body.innerText.includes('duration 1,000,000,000 s')")
    assert len(submitted) == 1  # the cutoff is still refused ("abc"): nothing computed yet
    type_cutoff(page, "0.8", leave="Enter")
    wait_for_result(page, target)
    wait_until(lambda: app.wait(0.1) and not app.refused and cutoff_of(app.result.params) == 0.8)
    assert app.result.params.scenario.duration == 20.0
    page.wait_for_function("() => !document.body.innerText.includes('is outside')")

    # a set loaded programmatically (Campaign → Load best goes through set_params) shows its exact values
    best = dataclasses.replace(
        SHORT,
        accel_washout=dataclasses.replace(SHORT.accel_washout, translation_x=dataclasses.replace(
            SHORT.accel_washout.translation_x, cutoff_hz=0.6466)),
        clik=dataclasses.replace(SHORT.clik, position_gain=349.82))
    target = app.results + 1
    app.set_params(best)
    wait_for_result(page, target)
    page.wait_for_function("() => Array.from(document.querySelectorAll('input')).some(i => i.value === '0.6466')")
    page.get_by_text("CLIK", exact=True).first.click()
    assert page.get_by_label("Kp position gain (1/s)", exact=True).input_value() == "349.82"
    assert cutoff_box(page).input_value() == "0.6466"

    # item 9: every visible input on every tab has a label get_by_label finds
    for tab in ("Tune", "Results", "Robot", "Sensor test", "Campaign"):
        page.get_by_role("tab", name=tab).click()
        with contextlib.suppress(PlaywrightTimeout):  # labels are tied on the animation frame after a render
            page.wait_for_function(f"() => ({UNLABELLED_INPUTS})().length === 0", timeout=15_000)
        assert page.evaluate(UNLABELLED_INPUTS) == [], tab
    page.get_by_role("tab", name="Results").click()
    assert page.get_by_label("session name", exact=True).input_value() == app.sessions.session_name.value  # its box
    page.get_by_role("tab", name="Tune").click()

    # item 4: a second browser is counted, and its change is announced on the first page with old → new
    page.get_by_text("2 browsers connected").first.wait_for()
    target = app.results + 1
    type_cutoff(other, "0.9", leave="Enter")
    page.get_by_text("Translation x cutoff 0.6466 → 0.9, from another browser").first.wait_for()
    wait_for_result(page, target)
    assert cutoff_box(page).input_value() == "0.9"
    other.close()
    page.get_by_text("1 browser connected").first.wait_for()
    page.screenshot(path=str(tmp_path / "typed.png"))


LAYOUT_PROBE = """() => ({
    frames: window.__viserTestpoints.rendererInfo.render.frame,
    sensor: window.__viserMutable.nodeRefFromName['/sensor'].position.toArray(),
    plot: Math.max(...Array.from(document.querySelectorAll('.uplot canvas')).map(c => c.getBoundingClientRect().width)),
})"""
"""What the page shows: three.js's count of rendered frames, the sensor frame's position in the page's scene, the
width of the widest plot canvas (a signal plot; the shared page may hold charts of tabs visited before, at width 0)."""


@needs_chromium
def test_analysis_layout_pauses_the_3d_view_and_the_3d_layout_shows_the_last_pose(workbench_page) -> None:  # noqa: ANN001
    """Issue 19 (a layout the user switches): by default (Analysis) the signal plots are ≥ 900 px wide on the
    1600 px page and the 3-D view renders no frame, not even viser's once-a-second heartbeat, through a whole
    change; the scene still takes the new pose, and choosing "3-D" renders it: the sensor frame where the server
    put it for the last result, and narrower plots."""
    with workbench_page as (app, port, page):
        layout = app.analysis.layout
        assert layout.layout == ANALYSIS and layout.control.value == ANALYSIS
        try:
            app.playback.seek(10.0)  # mid-run, where the washout moves the sensor
            wait_until(lambda: np.allclose(page.evaluate(LAYOUT_PROBE)["sensor"], app.view.sensor.position,
                                           atol=1e-6))  # scene messages are applied while paused
            page.wait_for_timeout(1000)  # frames the page drew while it loaded, before the layout's style came
            first = page.evaluate(LAYOUT_PROBE)
            assert first["plot"] >= 900
            before = np.array(app.view.sensor.position)
            target = app.results + 1
            type_cutoff(page, "1.3", leave="Enter")
            wait_for_result(page, target)
            assert app.wait(60) and app.result is not None
            assert app.result.params.accel_washout.translation_x.cutoff_hz == 1.3
            after = np.array(app.view.sensor.position)
            assert not np.allclose(before, after, atol=1e-6)  # the change moved the sensor at 10 s
            page.wait_for_timeout(2500)  # the heartbeat would have drawn two frames by now
            paused = page.evaluate(LAYOUT_PROBE)
            assert paused["frames"] == first["frames"], (first, paused)  # no frame through the change
            page.get_by_label(LAYOUT_LABEL, exact=True).click()
            page.get_by_role("option", name=THREE_D).click()
            wait_until(lambda: layout.layout == THREE_D)
            page.wait_for_function("n => window.__viserTestpoints.rendererInfo.render.frame > n",
                                   arg=paused["frames"])
            # the 3-D view took width from the plots (the charts resize on their own observer, a moment later)
            page.wait_for_function(f"() => ({LAYOUT_PROBE})().plot < 700")
            shown = page.evaluate(LAYOUT_PROBE)
            np.testing.assert_allclose(shown["sensor"], after, atol=1e-6)
        finally:
            layout.control.value = ANALYSIS  # the module's other tests start in the default layout
        assert layout.layout == ANALYSIS
