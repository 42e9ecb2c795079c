"""Issue 19 in real Chromium: the value typed is the value computed (item 1), refusals next to the control and
on every page (items 4, 5), every input labelled (item 9).

The oracle for "what was computed" is the ParameterSet the worker was actually handed (``app.worker.submit``
is wrapped to record it) and the params of the result shown — never the box's own text.
"""

from __future__ import annotations

import contextlib
import dataclasses
from pathlib import Path

from playwright.sync_api import TimeoutError as PlaywrightTimeout
from test_browser import (
    SHORT,
    chromium_page,
    cutoff_box,
    needs_chromium,
    running_workbench,
    type_cutoff,
    wait_for_result,
    wait_until,
)

from pipeline.files.params import ParameterSet

UNLABELLED_INPUTS = """() => Array.from(document.querySelectorAll('input:not([type=hidden]), textarea'))
    .filter(i => i.offsetParent !== null && i.type !== 'file')
    .filter(i => !(i.labels && i.labels.length) && !i.getAttribute('aria-labelledby') && !i.getAttribute('aria-label'))
    .map(i => i.outerHTML.slice(0, 120))"""


def cutoff_of(params: ParameterSet) -> float:
    return params.accel_washout.translation_x.cutoff_hz


@needs_chromium
def test_typed_numbers_are_computed_exactly_or_refused_in_words(tmp_path: Path) -> None:
    with running_workbench(tmp_path / "sessions", SHORT) as (app, port), chromium_page(port) as page:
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
        assert page.get_by_label("session name", exact=True).input_value() == "my-session"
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
