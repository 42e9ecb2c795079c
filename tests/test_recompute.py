"""The progressive recompute (issue 19 item 2, app/recompute.py): a coarse pass on the first seconds, shown as
a PREVIEW, then the whole run; a newer change drops an older pass; a preview is never exported or pinned.

Oracles: the coarse window's length by hand from the stated rule; the coarse pass's traces against the whole
run's own traces over the same seconds (the stages up to the rig are causal, so they must agree there)."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np
import pytest
import viser
from test_app import binding, free_port

from app.preview import PreviewWindow
from app.recompute import Recompute, coarse_window
from app.workbench import Workbench, build_workbench
from pipeline.errors import ParameterError
from pipeline.files.params import ParameterSet

DEFAULTS = ParameterSet()
RUN = dataclasses.replace(DEFAULTS, scenario=dataclasses.replace(DEFAULTS.scenario, name="braking", duration=24.0),
                          rig=dataclasses.replace(DEFAULTS.rig, model="second_order"))
"""24 s: the shortest run that gets a coarse pass (3 × the 8 s shortest window)."""
CUTOFF = ("accel_washout", "translation_x", "cutoff_hz")


def test_coarse_window_by_hand() -> None:
    assert coarse_window(60.0) == PreviewWindow(0.0, 10.0)  # a sixth of 60 s
    assert coarse_window(24.0) == PreviewWindow(0.0, 8.0)  # a sixth is 4 s: the 8 s floor, 24 = 3 × 8
    assert coarse_window(23.9) is None  # shorter than 3 windows: computed whole at once
    assert coarse_window(3600.0) == PreviewWindow(0.0, 20.0)  # a sixth is 600 s: the 20 s cap


def test_coarse_pass_traces_are_the_whole_runs_over_its_window() -> None:
    shown: list[tuple[PreviewWindow, object]] = []
    checks = {"n": 0}

    def check() -> None:
        checks["n"] += 1

    whole = Recompute().run(RUN, None, lambda stage, fraction: None, check, lambda w, r: shown.append((w, r)))
    assert len(shown) == 1
    window, coarse = shown[0]
    assert window == PreviewWindow(0.0, 8.0) and checks["n"] > 0  # the coarse stages asked whether to go on
    n = coarse.clik.t.shape[0]
    assert n == 4001 and whole.clik.t.shape[0] == 12001  # 8 s and 24 s at 2 ms
    np.testing.assert_array_equal(coarse.clik.q, whole.clik.q[:n])  # washout and CLIK: causal, bit for bit
    np.testing.assert_array_equal(coarse.reference, whole.reference[:n])
    early = coarse.clik.t < 6.0  # the pre-compensation's band-limited inverse looks ~1.8 s ahead
    np.testing.assert_allclose(coarse.rig.actual[early], whole.rig.actual[:n][early], rtol=0, atol=1e-8)
    np.testing.assert_allclose(coarse.rig.reproduced[early], whole.rig.reproduced[:n][early], rtol=0, atol=1e-5)
    assert not np.allclose(coarse.rig.command[-100:], whole.rig.command[n - 100:n], rtol=0, atol=1e-9)  # and does


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Workbench]:
    """One workbench for the module's tests (each changes the cutoff to a value of its own)."""
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    workbench = build_workbench(server, RUN, sessions_dir=tmp_path_factory.mktemp("sessions"))
    try:
        assert workbench.wait(120) and workbench.result is not None, workbench.status.content
        yield workbench
    finally:
        workbench.close()
        server.stop()


def test_preview_first_labelled_and_never_exported(app: Workbench) -> None:
    seen: list[dict[str, object]] = []
    show = app.analysis.show_signals  # the preview draws the signal plots only

    def spy(result, preview: bool = False) -> None:  # noqa: ANN001
        show(result, preview)
        if app.preview is not None and app.preview[0] is result:  # the coarse pass being shown
            try:
                app.current_result()
                exportable = True
            except ParameterError:
                exportable = False
            seen.append({"samples": result.clik.t.shape[0], "exportable": exportable,
                         "export_disabled": app.sessions.export_button.disabled})

    app.analysis.show_signals = spy
    cutoff = binding(app, *CUTOFF)
    cutoff.handle.value = 0.6
    assert app.wait(120)
    assert seen == [{"samples": 4001, "exportable": False, "export_disabled": True}]
    # shown: the coarse pass's verdict, labelled, on the verdict line and on top of the plots
    assert app.preview is None and app.result.params.accel_washout.translation_x.cutoff_hz == 0.6
    assert app.result.clik.t.shape[0] == 12001 and "PREVIEW" not in app.verdict_md.content
    assert app.current_result() is app.result


def test_preview_text_while_the_whole_run_computes(app: Workbench) -> None:
    texts: list[str] = []
    on_preview = app._on_preview  # noqa: SLF001 (the test observes the shell's own delivery)

    def spy(request, coarse, result) -> None:  # noqa: ANN001
        on_preview(request, coarse, result)
        texts.append(app.verdict_md.content)

    app._on_preview = spy  # noqa: SLF001
    binding(app, *CUTOFF).handle.value = 0.7
    assert app.wait(120)
    assert len(texts) == 1 and texts[0].startswith("**PREVIEW** of 0–8 s")
    assert "the whole run is computing" in texts[0]
    binding(app, *CUTOFF).handle.value = 0.7  # unchanged: nothing recomputes, no preview
    assert app.wait(60) and len(texts) == 1


def test_a_newer_change_drops_the_older_preview(app: Workbench) -> None:
    shown: list[float] = []
    show = app.analysis.show_signals  # drawn by the preview and by every whole result
    app.analysis.show_signals = lambda result, preview=False: (
        shown.append(result.params.accel_washout.translation_x.cutoff_hz), show(result, preview))
    cutoff = binding(app, *CUTOFF)
    coarse_run = app.recompute.coarse_pipeline.run
    calls = {"n": 0}

    def run_then_change(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        result = coarse_run(*args, **kwargs)
        calls["n"] += 1
        if calls["n"] == 1:
            cutoff.handle.value = 0.9  # typed while the 0.5 Hz coarse pass computed
        return result

    app.recompute.coarse_pipeline.run = run_then_change
    cutoff.handle.value = 0.5
    assert app.wait(120)
    assert 0.5 not in shown  # the outdated preview never reached the plots, nor its whole pass
    assert shown == [0.9, 0.9]  # the newer change's preview, then its whole run
    assert app.result.params.accel_washout.translation_x.cutoff_hz == 0.9 and app.preview is None
