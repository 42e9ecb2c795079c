"""The workbench without a browser: GUI handles set programmatically, the worker observed.

Assigning ``handle.value`` runs the handle's ``on_update`` callbacks synchronously (viser
``_GuiInputHandle.value`` setter, with ``client=None``); a browser update runs the same callbacks from viser's
thread pool after setting the same value, so both paths go through ``TuneView.on_control``.
"""

from __future__ import annotations

import dataclasses
import json
import socket
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import viser

from app import plots, sensor_tab
from app.panels import Binding
from app.units import SENSOR_UNITS, SI
from app.workbench import Workbench, build_workbench
from pipeline.files.params import ParameterSet, params_to_dict

SHORT = dataclasses.replace(
    ParameterSet(), scenario=dataclasses.replace(ParameterSet().scenario, name="tilt-step", duration=12.0)
)


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture
def app(tmp_path: Path) -> Iterator[Workbench]:
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    workbench = build_workbench(server, SHORT, sessions_dir=tmp_path / "sessions")
    try:
        assert workbench.wait(60)
        assert workbench.result is not None, workbench.status.content
        yield workbench
    finally:
        workbench.close()
        server.stop()


def binding(app: Workbench, *path: str) -> Binding:
    return next(b for b in app.tune.bindings if b.path == path)


def test_cutoff_slider_recomputes_result_and_plots(app: Workbench) -> None:
    first = app.result
    assert first is not None
    plot_before = app.analysis.channel_plots[0].data[2].copy()
    bode_before = app.analysis.bode_mag.data[1].copy()
    cutoff = binding(app, "accel_washout", "translation_x", "cutoff_hz")
    assert cutoff.handle.label == "cutoff (Hz)" and cutoff.handle.value == 0.8  # typed and shown in Hz (issue 14)
    cutoff.handle.value = 1.1
    assert app.wait(60)
    assert app.result is not first
    hz = app.result.params.accel_washout.translation_x.cutoff_hz
    assert hz == 1.1
    assert not np.array_equal(plot_before, app.analysis.channel_plots[0].data[2])
    assert not np.array_equal(bode_before, app.analysis.bode_mag.data[1])
    assert app.result.timings["robot"] == 0.0  # the robot stage was reused
    assert "ready" in app.status.content
    error_series = app.analysis.channel_plots[0].series[3]
    assert error_series["label"].startswith("error") and error_series["scale"] == "err"  # its own axis
    assert [axis.get("scale") for axis in app.analysis.channel_plots[0].axes][-1] == "err"
    # issue 19 item 3: the change history names the control and the verdicts; a pinned baseline is compared
    assert "Translation x cutoff 0.8 → 1.1: " in app.history.history_md.content
    assert app.history.pin_current()
    cutoff.handle.value = 0.8
    assert app.wait(60) and "| fx | " in app.history.baseline_md.content
    assert "Δ (points)" in app.history.baseline_md.content


def test_storm_of_updates_ends_on_the_last_value(app: Workbench) -> None:
    gain = binding(app, "accel_washout", "translation_x", "gain")
    values = [round(0.5 + 0.05 * (i % 20), 2) for i in range(999)] + [0.35]
    for value in values:
        gain.handle.value = value
    assert app.wait(60), "worker did not settle"  # bounded wait, not a timing assertion
    assert app.state["accel_washout"]["translation_x"]["gain"] == 0.35
    assert app.result is not None and app.result.params.accel_washout.translation_x.gain == 0.35
    assert app.error is None


def test_invalid_combination_shows_the_message_and_keeps_the_result(app: Workbench) -> None:
    good = app.result
    kp = binding(app, "clik", "position_gain")
    kp.handle.value = 900.0  # × 2 ms = 1.8 ≥ 1
    assert app.wait(30)
    assert app.result is good
    assert app.error is not None and "Kp position gain 900 1/s is outside 0.1–495 1/s" in app.error  # screen words
    assert "position_gain" not in app.error and "Value error" not in app.error
    assert "last good result" in app.status.content
    assert "PASS" not in app.verdict_md.content
    assert app.sessions.export_button.disabled and app.sessions.draft_button.disabled
    kp.handle.value = 100.0
    assert app.wait(60)
    assert app.error is None and app.result is not good


def test_exception_in_recompute_is_shown_and_next_change_recomputes(app: Workbench, monkeypatch) -> None:
    original = app.pipeline.run
    calls = {"n": 0}

    def broken(params, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 1:
            raise RuntimeError("boom in the pipeline")
        return original(params, *args, **kwargs)

    monkeypatch.setattr(app.pipeline, "run", broken)
    good = app.result
    damping = binding(app, "accel_washout", "translation_x", "damping")
    damping.handle.value = 1.3
    assert app.wait(30)
    assert app.result is good
    assert "boom in the pipeline" in app.status.content and "RuntimeError" in (app.error or "")
    damping.handle.value = 1.4
    assert app.wait(60)
    assert app.error is None
    assert app.result is not good and app.result.params.accel_washout.translation_x.damping == 1.4


def test_export_refuses_failing_verdict_then_draft_and_load_round_trip(app: Workbench) -> None:
    assert app.result is not None
    impossible = dataclasses.replace(app.result.params.thresholds, max_nrmse=1e-9)  # make the verdict fail
    app.set_params(dataclasses.replace(app.result.params, thresholds=impossible))
    assert app.wait(60)
    assert not app.result.metrics.verdict.passed
    assert app.sessions.export("../../etc/passwd") is None  # refused: verdict fails
    path = app.sessions.export("../../etc/passwd", draft=True)
    assert path is not None and path.parent == app.sessions_dir.resolve() and path.name == "etc_passwd.draft.json"
    saved = params_to_dict(app.result.params)
    assert json.loads(path.read_text())["params"] == saved
    # Change many controls, then load: every control and the state come back.
    for b in app.tune.bindings:
        if b.path[-1] in ("cutoff_hz", "gain", "damping", "position_gain"):
            b.handle.value = b.handle.min if getattr(b.handle, "min", None) is not None else b.handle.value / 2
    binding(app, "mode").handle.value = "gyroscope"
    assert app.wait(60)
    assert app.state != saved
    assert app.sessions.load(path)
    assert app.wait(60)
    assert app.state == saved
    assert params_to_dict(app.result.params) == saved
    for b in app.tune.bindings:
        value = b.path and saved
        for key in b.path:
            value = value[key]
        if b.path == ("scenario", "name"):
            assert b.handle.value == value
        else:
            assert b.handle.value == b.to_ui(value), b.path


def test_validated_export_of_a_passing_set(app: Workbench) -> None:
    from test_sessions import LENIENT

    app.set_params(LENIENT)  # braking with thresholds nothing fails
    assert app.wait(60)
    assert app.result.metrics.verdict.passed, app.result.metrics.verdict.failures
    path = app.sessions.export("ok-set")
    assert path is not None and path.name == "ok-set.json"
    data = json.loads(path.read_text())
    assert data["draft"] is False and data["scenario"]["digest"] == app.result.scenario.digest()
    assert "ok-set.json" in app.sessions.session_list.options


def test_bad_csv_keeps_the_previous_scenario(app: Workbench, tmp_path: Path) -> None:
    before = app.result
    assert not app.tune.use_csv("broken.csv", b"t,fx\n0,1\n")
    assert app.wait(10)
    assert app.result is before and app.state["scenario"]["name"] == "tilt-step"
    t = np.arange(0, 6.0, 0.002)
    rows = "\n".join(f"{x:.3f},0,0,9.81,0,0,0" for x in t)
    assert app.tune.use_csv("flat.csv", f"t,fx,fy,fz,wx,wy,wz\n{rows}\n".encode())
    assert app.wait(60)
    assert app.result is not before and app.result.scenario.n == t.size
    assert binding(app, "scenario", "name").handle.value == "file: flat.csv"  # named after the file
    assert app.result.scenario.name == "flat"


def test_reset_restores_defaults_but_keeps_the_scenario(app: Workbench) -> None:
    binding(app, "clik", "null_space_gain").handle.value = 3.0
    app.tune.reset()
    assert app.wait(60)
    assert app.result.params == SHORT


def test_plot_decimation_keeps_peaks() -> None:
    x = np.linspace(0.0, 100.0, 200_001)
    y = np.sin(x)
    y[123_457] = 50.0
    out = plots.minmax_decimate(x, [y, -y], max_points=4000)
    assert len(out) == 3 and all(column.shape == out[0].shape for column in out)
    assert 3000 < out[0].shape[0] <= 4000
    assert np.all(np.diff(out[0]) >= 0)
    assert out[1].max() == 50.0 and out[2].min() == -50.0
    short = plots.minmax_decimate(x[:10], [y[:10]])
    assert short[0].shape == (10,)


def test_bode_of_complementary_path_is_flat() -> None:
    (magnitude, labels), (phase, _) = plots.bode_data(ParameterSet().accel_washout)
    path_x = magnitude[labels.index("path x (transl.+tilt)")]
    assert np.allclose(path_x, 0.0, atol=1e-6)
    assert len(magnitude) == len(labels) == len(phase)


def test_an_edit_from_another_thread_is_not_swallowed_while_the_state_is_mirrored(app: Workbench) -> None:
    """A browser edit (viser's thread pool) arriving while the playback/worker thread mirrors values is kept."""
    import threading

    gain = binding(app, "accel_washout", "translation_x", "gain")
    mirroring = threading.Event()
    release = threading.Event()

    def mirror() -> None:
        with app.quiet():
            mirroring.set()
            release.wait(10)

    holder = threading.Thread(target=mirror)
    holder.start()
    assert mirroring.wait(10)
    editor = threading.Thread(target=lambda: setattr(gain.handle, "value", 0.55))
    editor.start()
    release.set()
    editor.join(10)
    holder.join(10)
    assert app.wait(60)
    assert app.state["accel_washout"]["translation_x"]["gain"] == 0.55
    assert app.result.params.accel_washout.translation_x.gain == 0.55


def test_reuploading_a_csv_under_the_same_name_uses_the_new_data(app: Workbench, tmp_path: Path) -> None:
    from pipeline.scenario.csvio import save_csv
    from pipeline.scenario.runs import make_scenario

    base = make_scenario("tilt-step", sample_rate=500.0, duration=12.0)
    first = tmp_path / "first.csv"
    save_csv(base, first)
    second_scenario = dataclasses.replace(base, specific_force=base.specific_force * np.array([-1.0, 1.0, 1.0]))
    second = tmp_path / "second.csv"
    save_csv(second_scenario, second)
    assert app.tune.use_csv("run.csv", first.read_bytes())
    assert app.wait(60)
    assert app.result.reference[-1, 0] == pytest.approx(0.3, abs=1e-3)
    assert app.tune.use_csv("run.csv", second.read_bytes())
    assert app.wait(60)
    assert app.result.reference[-1, 0] == pytest.approx(-0.3, abs=1e-3)


def test_out_of_range_cutoff_is_refused_in_words_not_clamped(app: Workbench) -> None:
    good = app.result
    cutoff = binding(app, "accel_washout", "translation_x", "cutoff_hz")
    cutoff.handle.value = 100.0  # Hz, above the 20 Hz end
    assert app.wait(30)
    assert app.result is good and app.state["accel_washout"]["translation_x"]["cutoff_hz"] == 0.8
    assert app.error is not None and "Translation x cutoff 100 Hz is outside 0.01–20 Hz" in app.error
    assert "NOT COMPUTED" in app.verdict_md.content and "PASS" not in app.verdict_md.content
    assert app.sessions.export_button.disabled and app.sessions.session_download.disabled
    cutoff.handle.value = 2.0
    assert app.wait(60)
    assert app.error is None and app.result.params.accel_washout.translation_x.cutoff_hz == 2.0
    assert "NOT COMPUTED" not in app.verdict_md.content and not app.sessions.draft_button.disabled


def test_gain_range_follows_the_controller_period(app: Workbench) -> None:
    kp = binding(app, "clik", "position_gain")
    period = binding(app, "clik", "period")
    kp.handle.value = 400.0  # valid at 2 ms (0.8)
    assert app.wait(60) and app.error is None and app.result.params.clik.position_gain == 400.0
    period.handle.value = 5.0  # ms: 400 × 5 ms = 2 — Kp is refused although it was not touched
    assert app.wait(30)
    assert "Kp position gain 400 1/s is outside 0.1–198 1/s" in (app.error or "")
    assert "198 1/s" in kp.handle.hint
    period.handle.value = 2.0  # back: the shown Kp is valid again and applied
    assert app.wait(60)
    assert app.error is None and app.result.params.clik.position_gain == 400.0


def test_controls_follow_mode_and_split(app: Workbench) -> None:
    assert app.folders["translation_x"].visible and not app.folders["tilt_x"].visible  # complementary split
    assert not app.folders["gyro"].visible
    binding(app, "accel_washout", "split").handle.value = "classical"
    assert app.folders["tilt_x"].visible
    binding(app, "mode").handle.value = "gyroscope"
    assert app.wait(60)
    assert app.folders["gyro"].visible and not app.folders["translation_x"].visible
    assert not app.analysis.bode_mag.visible


def test_preview_window_and_cancel(app: Workbench) -> None:
    app.tune.preview_length.value = 6.0
    app.tune.preview_start.value = 2.0
    app.tune.preview_on.value = True
    assert app.wait(60)
    assert app.result_window is not None and app.result.clik.t[-1] == pytest.approx(6.0, abs=0.01)
    assert "**PREVIEW** of 2–8 s" in app.verdict_md.content and "PASS" not in app.verdict_md.content
    assert app.sessions.export_button.disabled and app.sessions.joints_button.disabled
    assert app.sessions.export("x", draft=True) is None
    app.tune.preview_on.value = False
    assert app.wait(60) and app.result_window is None and app.result.clik.t[-1] == pytest.approx(12.0, abs=0.01)

    # cancel: the progress callback raises at the next report; the shown result stays, marked not computed
    import threading

    entered, release = threading.Event(), threading.Event()
    original = app._on_progress

    def slow(stage: str, fraction: float) -> None:
        entered.set()
        release.wait(10)
        original(stage, fraction)

    app._on_progress = slow  # type: ignore[method-assign]
    shown = app.result
    binding(app, "accel_washout", "translation_x", "gain").handle.value = 0.9
    assert entered.wait(10)
    assert app.cancel()
    release.set()
    assert app.wait(60)
    app._on_progress = original  # type: ignore[method-assign]
    assert app.result is shown and app.worker.cancelled == 1
    assert "cancelled" in app.status.content and "PASS" not in app.verdict_md.content


def test_session_download_upload_and_overwrite(app: Workbench) -> None:
    name, content = app.sessions.session_file("Ärger 2")
    assert name == "Ärger_2.json" or name == "Ärger_2.draft.json"
    binding(app, "accel_washout", "translation_x", "gain").handle.value = 0.5
    assert app.wait(60) and app.result.params.accel_washout.translation_x.gain == 0.5
    assert app.sessions.use_session_file(name, content)
    assert app.wait(60) and app.result.params == SHORT
    assert not app.sessions.use_session_file("bad.json", b"{not json")
    path = app.sessions.export("Ärger 2", draft=True)
    assert path is not None and path.name == "Ärger_2.draft.json"
    assert app.sessions.export("Ärger 2", draft=True) is None  # exists: refused without confirmation
    assert app.sessions.export("Ärger 2", draft=True, overwrite=True) == path
    app.sessions.session_name.value = "Ärger 2"
    assert app.download_name("joints") == "Ärger_2_tilt-step_joints.csv"


def test_one_line_per_limit_event() -> None:
    import pipeline
    from app.tables import merged_findings

    defaults = ParameterSet()
    # strict limits: the CLIK holds the estimated acceleration limits only then (issue 24)
    params = dataclasses.replace(defaults, mode="gyro",
                                 robot=dataclasses.replace(defaults.robot, name="ur5", strict_limits=True),
                                 scenario=dataclasses.replace(defaults.scenario, duration=8.0))
    result = pipeline.run(params=params)
    failures, warnings = merged_findings(result)
    lines = failures + warnings
    held = [e for e in result.clik.events if e.kind == "acceleration"]
    assert held, "the UR5 in gyro mode should saturate an acceleration limit (issue 14)"
    for event in held:
        about = [line for line in lines if line.startswith(f"joint {event.joint + 1} (") and "acceleration" in line]
        assert len(about) == 1, about  # one line per event, naming the peak time and the first held step
        assert f"{event.steps} controller steps" in about[0] and "peak" in about[0]


def test_bode_cutoff_markers_sit_on_each_block_at_its_cutoff() -> None:
    washout = ParameterSet().accel_washout
    (magnitude, labels), _ = plots.bode_data(washout)
    hz, marker = magnitude[0], magnitude[labels.index("cutoff")]
    k = int(np.flatnonzero(hz == washout.translation_z.cutoff_hz)[0])
    assert marker[k] == magnitude[labels.index("translation z")][k]
    # hand calculation: the z block is HP(0.1 Hz, ζ = 1) × drift compensator (0.25 Hz, ζ = 1). A 2nd-order
    # high-pass with ζ = 1 is 1/2 at its corner; the drift term at f/f_d = 0.4 is 0.16 / |1 − 0.16 + 0.8j|
    drift = 0.16 / abs(complex(1 - 0.16, 0.8))
    assert marker[k] == pytest.approx(20 * np.log10(0.5 * drift), abs=0.01)
    distinct = {washout.translation_x.cutoff_hz, washout.translation_z.cutoff_hz, washout.drift_cutoff_hz}
    # complementary split (default): no dot for the unused Tilt x/y low-pass cutoff
    assert np.count_nonzero(np.isfinite(marker)) == len(distinct)


def test_cursor_column_marks_one_sample() -> None:
    x = np.linspace(0.0, 10.0, 101)
    data = (x, np.zeros_like(x), np.sin(x), np.zeros_like(x))
    out = plots.with_cursor(data, 3.0)
    assert len(out) == 5 and np.count_nonzero(np.isfinite(out[-1])) == 1
    assert out[-1][30] == pytest.approx(np.sin(3.0))


def test_fixed_y_range_covers_the_traces_and_skips_markers() -> None:
    x = np.linspace(0.0, 1.0, 11)
    marker = np.full(x.shape, np.nan)
    marker[3] = 100.0  # excluded by the column slice
    low, high = plots.y_range((x, np.full(x.shape, -2.0), np.full(x.shape, 3.0), marker), slice(1, -1))
    assert low == pytest.approx(-2.25) and high == pytest.approx(3.25)  # 5 % of the 5-unit span each side


# ------------------------------------------------------------------------------------------- the rig panel

SECOND_ORDER = "second order (typed below)"
IDEAL = "ideal (moves exactly as commanded)"


def test_rig_delay_typed_in_ms_sets_params_and_moves_the_measured_latency(app: Workbench) -> None:
    binding(app, "rig", "model").handle.value = SECOND_ORDER
    precompensation = binding(app, "rig", "precompensation")
    precompensation.handle.value = False
    assert app.wait(60) and app.error is None
    before = app.result.rig.latency["fx"]
    delay = binding(app, "rig", "delay")
    assert delay.handle.label == "transport delay (ms)" and delay.handle.value == 6.0  # typed and shown in ms
    delay.handle.value = 46.0
    assert app.wait(60) and app.error is None
    assert app.result.params.rig.delay == pytest.approx(0.046)
    # oracle: a pure transport delay shifts the sensor's reading by itself (the lag is unchanged), so the
    # cross-correlation latency grows by exactly the 40 ms added (within one 2 ms controller step)
    assert app.result.rig.latency["fx"] - before == pytest.approx(0.040, abs=0.002)
    table = app.results_view.metrics_md.content
    assert "Verdict on the rig" in table and "latency on the rig" in table and "NRMSE ideal" in table
    assert "predicted on the rig by a model (second order, latency " in app.verdict_md.content  # words, not the name
    assert "not yet checked against a measured run" in app.verdict_md.content  # a model's figure says so (issue 18)
    # pre-compensation advances the delay exactly: the latency on the rig is gone again (≪ one controller step)
    precompensation.handle.value = True
    assert app.wait(60) and abs(app.result.rig.latency["fx"]) < 0.001
    # the joint plots show what the verdict judges: the command sent (pre-compensated), not the ideal CLIK solution
    joints = app.result.metrics.joints
    accel = app.analysis.joint_accel_plot.data
    for j in range(6):
        assert np.max(accel[1 + j]) == pytest.approx(joints.peak_acceleration_ratio[j], rel=1e-9)
    assert joints.peak_acceleration_ratio != app.result.ideal_metrics.joints.peak_acceleration_ratio
    delay.handle.value = 2000.0  # refused in words, not clamped
    assert app.error is not None and "transport delay 2,000 ms is outside 0–1,000 ms" in app.error
    assert app.state["rig"]["delay"] == pytest.approx(0.046)


def test_rig_controls_follow_the_model_and_sessions_restore_them(app: Workbench) -> None:
    panel = app.tune.rig_panel
    model = binding(app, "rig", "model")
    delay = binding(app, "rig", "delay")
    joint3 = binding(app, "rig", "natural_frequency", 2)
    every = binding(app, "rig", "natural_frequency")
    precompensation = binding(app, "rig", "precompensation")
    cutoff = binding(app, "rig", "precompensation_cutoff")
    # robot default: the typed dynamics are not used (hidden), the default's values and source are said in words
    assert not delay.handle.visible and not every.handle.visible and not panel.per_joint_folder.visible
    assert "transport delay 6 ms" in panel.model_md.content and "C4G Open" in panel.model_md.content
    model.handle.value = SECOND_ORDER
    assert delay.handle.visible and every.handle.visible and panel.per_joint_folder.visible
    joint3.handle.value = 9.0  # a per-joint override
    assert app.state["rig"]["natural_frequency"] == [12.0, 12.0, 9.0, 12.0, 12.0, 12.0]
    every.handle.value = 10.0  # one value for all joints: the per-joint boxes follow
    assert app.state["rig"]["natural_frequency"] == [10.0] * 6 and joint3.handle.value == 10.0
    assert panel.start_button.visible
    delay.handle.value = 30.0
    panel.start_from_default()  # SMART SiX default: 6 ms, 12 Hz, ζ 0.7 (pipeline.rig.defaults)
    assert app.state["rig"]["delay"] == pytest.approx(0.006) and app.state["rig"]["natural_frequency"] == [12.0] * 6
    com_z = binding(app, "rig", "payload", "center_of_mass", 2)
    assert com_z.handle.label == "payload centre of mass z (mm)" and com_z.handle.value == 15.0
    com_z.handle.value = 40.0
    assert app.state["rig"]["payload"]["center_of_mass"] == [0.0, 0.0, 0.04]
    every.handle.value = 10.0
    joint3.handle.value = 5000.0
    assert "joint 3 natural frequency 5,000 Hz is outside" in app.error
    # the ideal model hides every dynamics control; a refused value in a hidden box does not block the recompute
    model.handle.value = IDEAL
    assert not delay.handle.visible and not every.handle.visible and not panel.per_joint_folder.visible
    assert not precompensation.handle.visible and not cutoff.handle.visible
    assert "ideal rig" in panel.model_md.content
    assert app.wait(60) and app.error is None and app.result.rig.model is None
    assert joint3.handle.value == 10.0  # the hidden box shows the stored value again
    assert not app.analysis.rig_plots.bode_mag.visible  # an ideal rig has no response to show
    model.handle.value = SECOND_ORDER
    precompensation.handle.value = False  # the cutoff does nothing now: disabled, with the reason
    assert cutoff.handle.visible and cutoff.handle.disabled and "does nothing" in panel.precompensation_md.content
    # a loaded session brings every rig value back onto the controls
    rig = dataclasses.replace(SHORT.rig, model="second_order", delay=0.012,
                              natural_frequency=(12.0, 12.0, 7.0, 12.0, 12.0, 12.0))
    app.set_params(dataclasses.replace(SHORT, rig=rig))
    assert model.handle.value == SECOND_ORDER and delay.handle.value == 12.0 and joint3.handle.value == 7.0
    assert precompensation.handle.value and not cutoff.handle.disabled
    assert app.wait(60) and app.result.params.rig.natural_frequency[2] == 7.0
    gain, phase = app.analysis.rig_plots.bode_mag.data, app.analysis.rig_plots.bode_phase.data
    # oracle (hand calculation): at 0.1 Hz the model's phase is −360°·f·(delay + 2ζ/ω_n) to first order
    expected = -360.0 * 0.1 * (0.012 + 2 * 0.7 / (2 * np.pi * 12.0))
    assert gain[0][0] == pytest.approx(0.1) and phase[1][0] == pytest.approx(expected, rel=0.01)
    assert abs(gain[1][0]) < 0.01  # unity DC gain


def test_strict_limits_box_switches_the_limit_policy_and_sessions_keep_it(app: Workbench) -> None:
    """Issue 24: the robot section's "strict limits" box is ``robot.strict_limits``: the run recomputes with every
    estimate hard (the CLIK gets the estimates as limits, the verdict says so) and a loaded set restores it."""
    strict = binding(app, "robot", "strict_limits")
    assert strict.handle.value is False and not app.result.params.robot.strict_limits
    assert "estimates (not published by the manufacturer) warn" in app.result.metrics.verdict.limit_source
    strict.handle.value = True
    assert app.wait(60) and app.error is None
    assert app.state["robot"]["strict_limits"] is True and app.result.params.robot.strict_limits
    assert app.result.metrics.verdict.limit_source.split(" — ")[1].startswith("strict limits: every estimate is hard")
    app.set_params(SHORT)  # a loaded set (or session) brings its own value back onto the box
    assert strict.handle.value is False
    assert app.wait(60) and not app.result.params.robot.strict_limits


def test_torque_plots_draw_only_published_limits(app: Workbench) -> None:
    plots_ = app.analysis.rig_plots.torque_plots
    for j in range(3):  # SMART SiX: Comau publishes no joint torque limits (only wrist payload moments)
        labels = [series["label"] for series in plots_[j].series]
        assert not any("limit" in label for label in labels), labels
        assert "no published torque limit" in plots_[j].title
    labels = [series["label"] for series in plots_[3].series]
    k = labels.index("payload limit +11.7 N·m")  # SMART SiX manual: axis 4 allowable moment 11.7 N·m
    assert np.all(plots_[3].data[k] == 11.7) and "payload moment limit 11.7 N·m" in plots_[3].title
    binding(app, "robot", "name").handle.value = "ur10"
    assert app.wait(120) and app.error is None
    labels = [series["label"] for series in plots_[0].series]
    k = labels.index("limit +330 N·m")  # UR10 base joint: 330 N·m (ur_description effort)
    assert np.all(plots_[0].data[k] == 330.0) and np.all(plots_[0].data[k + 1] == -330.0)
    assert "torque limit 330 N·m" in plots_[0].title
    assert "Universal Robots' published maximum joint torques" in app.analysis.rig_plots.torque_note.content
    # the plotted torque is the result's (min/max decimation keeps its peak)
    assert np.max(np.abs(plots_[0].data[1])) == pytest.approx(app.result.rig.torques.peak[0])
# ------------------------------------------------------------------------------ Robot → Export to robot (issue 10)

COMAU_CALIBRATION_DEG = (0.0, 0.0, -90.0, 0.0, 90.0, 0.0)  # SMART SiX manual, controller convention (DESIGN.md)


def _capture_downloads(app: Workbench, monkeypatch) -> list[tuple[str, bytes]]:
    sent: list[tuple[str, bytes]] = []
    monkeypatch.setattr(app.server, "send_file_download",
                        lambda name, content, **_kw: sent.append((name, bytes(content))))
    return sent


def _first_data_row(content: bytes) -> list[float]:
    row = next(line for line in content.decode().splitlines() if line.strip() and not line.startswith("#"))
    return [float(v) for v in row.split()]


def test_export_to_robot_downloads_a_c4g_that_starts_at_home(app: Workbench, monkeypatch) -> None:
    sent = _capture_downloads(app, monkeypatch)
    panel = app.program_panel
    assert app.result.robot.spec.name == "smart_six"
    assert panel.format.options == ("Comau C4G Open (.c4g)", "ROS 2 trajectory goal (.yaml)", "ROS 2 bag, MCAP (.zip)")
    panel.format.value = "Comau C4G Open (.c4g)"
    panel.fade.handle.value = 1.5
    assert panel.build() is not None and len(sent) == 1
    name, content = sent[0]
    assert name == "my-session_tilt-step_program.c4g"
    np.testing.assert_allclose(_first_data_row(content), COMAU_CALIBRATION_DEG, atol=1e-9)
    assert panel.verdict_md.content.startswith("**PASS**")
    assert "fade-in/out 1.5 s" in panel.summary_md.content and "peak torque" not in panel.verdict_md.content
    assert "limit not published" in panel.summary_md.content  # SMART SiX joint torques
    panel.home.value = "10, 5, -80, 0, 80, 0"  # a typed home, controller convention
    assert panel.build() is not None and len(sent) == 2
    np.testing.assert_allclose(_first_data_row(sent[1][1]), (10.0, 5.0, -80.0, 0.0, 80.0, 0.0), atol=1e-9)


def test_export_to_robot_refused_program_shows_the_checker_line_and_downloads_nothing(
    app: Workbench, monkeypatch
) -> None:
    sent = _capture_downloads(app, monkeypatch)
    panel = app.program_panel
    # home with axis 5 at 0° (tool horizontal, along the forearm): 12 kg at ≈ 0.11 m from axis 5 is ≈ 13 N·m of
    # static payload moment, over the SMART SiX wrist's allowable 11.7 N·m (m·g·lever; the threshold is ≈ 10.8 kg)
    panel.home.value = "0, 0, -90, 0, 0, 0"
    panel.payload.handle.value = 12.0
    assert panel.build() is None and sent == []
    verdict = panel.verdict_md.content
    assert verdict.startswith("**REFUSED** by the program checker, nothing downloaded: program refused")
    assert "payload moment: joint_5 needs" in verdict and "at t = 0.000 s" in verdict and "11.7 N·m" in verdict
    assert "12 kg payload" in verdict and "\n" not in verdict
    assert panel.summary_md.content == ""
    panel.payload.handle.value = 0.4
    panel.home.value = "0, 0, -90"
    assert panel.build() is None and sent == []
    assert "home pose (°): 3 values typed" in panel.verdict_md.content
    panel.home.value = ""
    panel.fade.handle.value = 75.0
    assert panel.build() is None and sent == []
    assert "fade-in/out 75 s is outside 0–60 s" in panel.verdict_md.content


# ------------------------------------------------------------------------------------- Campaign tab (issue 12)

CAMPAIGN = dataclasses.replace(
    ParameterSet(), scenario=dataclasses.replace(ParameterSet().scenario, name="tilt-step", duration=8.0)
)


@pytest.fixture
def campaign_app(tmp_path: Path) -> Iterator[Workbench]:
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    workbench = build_workbench(server, CAMPAIGN, sessions_dir=tmp_path / "sessions")
    try:
        assert workbench.wait(60) and workbench.result is not None, workbench.status.content
        yield workbench
    finally:
        tab = workbench.campaign_tab
        if tab.handle is not None:
            tab.handle.cancel()
            tab.handle.wait(60)
        workbench.close()
        server.stop()


def judged_worst_nrmse(result) -> float:  # noqa: ANN001
    """The worst judged NRMSE read straight off a result's (on-rig when present) metrics."""
    from pipeline.evaluation.metrics import MODE_CHANNELS

    channels = (result.rig.metrics if result.rig is not None else result.metrics).channels
    return max(v for c in MODE_CHANNELS[result.params.mode] for v in (channels[c].nrmse, channels[c].nrmse_band)
               if v is not None)


def test_campaign_tab_tune_scatter_load_best_and_save(campaign_app: Workbench) -> None:
    app, tab = campaign_app, campaign_app.campaign_tab
    tab.workers = 0  # inline: the 1-worker pool's ≈ 10 s start-up would dominate this test (the next one uses it)
    tab.budget.value = 12.5
    assert not tab.start() and "not a whole number" in tab.progress_md.content
    tab.budget.value = 900
    assert not tab.start() and "trial budget 900 trials is outside 2–500 trials" in tab.progress_md.content
    tab.budget.value = 5
    assert tab.start()
    assert not tab.start()  # a second Start while running is refused (in a notification; the first one goes on)
    assert tab.wait(60) and tab.handle.outcome is not None and not tab.handle.outcome.cancelled
    rows = tab.handle.rows()
    assert len(rows) == 5 and "trials **5 / 5**" in tab.progress_md.content and "finished" in tab.progress_md.content
    parameter = tab._names[tab.parameter.value]
    x, feasible, infeasible, default = (np.asarray(c) for c in tab.scatter.data)
    judged = [r for r in rows if r["objective"] is not None]
    assert len(x) == len(judged) and list(x) == sorted(float(r[parameter.name]) for r in judged)  # every trial
    assert np.all(np.isfinite(feasible) ^ np.isfinite(infeasible))  # each trial in exactly one colour
    assert sorted(np.concatenate([feasible[np.isfinite(feasible)], infeasible[np.isfinite(infeasible)]])) == \
        pytest.approx(sorted(100.0 * r["objective"] for r in judged))  # objective in %
    trial0 = next(r for r in rows if r["trial"] == 0)  # trial 0 = the defaults, ringed
    assert trial0[parameter.name] == 0.8 and np.nanmax(default) == pytest.approx(100.0 * trial0["objective"])
    best = min((r for r in rows if r["state"] == "feasible"), key=lambda r: r["objective"])
    assert f"{100 * best['objective']:.3g}" in tab.progress_md.content.replace(",", "")
    second = tab.parameter.options[1]  # issue 19 item 4: a refused pick keeps the last valid one, said beside it
    tab.parameter.value = second
    assert tab.parameter_md.content == ""
    tab.parameter._impl.value = "no such parameter"  # what a client could send
    tab._on_parameter(None)
    assert tab.parameter.value == second and "Not applied" in tab.parameter_md.content
    assert "is not one of its options" in tab.parameter_md.content
    tab.parameter.value = tab.parameter.options[0]
    assert tab.parameter_md.content == ""
    before = app.results
    assert tab.load_best()
    assert app.wait(60) and app.results > before and app.error is None
    for r in tab.handle.config.ranges:  # every tuned control follows the best trial
        for path in r.paths:
            assert app.state[path.split(".")[0]] is not None
            node = app.state
            for key in path.split("."):
                node = node[key]
            assert node == best[r.name], path
    assert app.result.params == tab.handle.best_params()
    assert judged_worst_nrmse(app.result) == pytest.approx(best["objective"], rel=1e-9)  # the GUI's own recompute
    assert binding(app, "accel_washout", "translation_x", "cutoff_hz").handle.value == best["translation_cutoff_hz"]
    paths = tab.save("my tune")
    assert paths is not None and paths["params"].name in ("my_tune.json", "my_tune.draft.json")
    assert (paths["study"] / "trials.csv").exists() and paths["params"].name in app.sessions.session_list.options
    assert tab.save("my tune") is None  # an existing name is refused, not overwritten


def test_campaign_tab_sliders_recompute_while_a_tune_runs_and_cancel_stops_it(campaign_app: Workbench) -> None:
    app, tab = campaign_app, campaign_app.campaign_tab
    assert tab.workers == 1  # the GUI's setting: the runs in one worker process, the GUI keeps the other core
    tab.budget.value = 6
    assert tab.start()
    before = app.results
    binding(app, "accel_washout", "translation_x", "gain").handle.value = 0.7
    assert app.wait(60) and app.results == before + 1  # the recompute's result arrived…
    assert app.result.params.accel_washout.translation_x.gain == 0.7
    assert not tab.handle.done and len(tab.handle.rows()) < 6  # …while the tune was unfinished
    assert tab.cancel()
    assert tab.wait(60) and tab.handle.outcome.cancelled
    # cancelled during the worker's start-up or after the trial in flight: fewer trials than the budget
    assert len(tab.handle.rows()) < 6 and "cancelled" in tab.progress_md.content and not tab.start_button.disabled
# ------------------------------------------------------------------------ sensor test tab (issue 11 item 6)

SENSOR_RATE = 200.0  # Hz, the simulated recording
SENSOR_OFFSET = 0.7375  # s, run time of the recording's first sample (not a multiple of the sample period)
SENSOR_GYRO_BIAS = (0.004, -0.002, 0.003)  # rad/s
SENSOR_ACCEL_BIAS = (0.05, -0.03, 0.08)  # m/s²


def _recording_csv(app: Workbench) -> bytes:
    """A recording of the app's current run simulated with the error model (known offset, biases, noise) and
    written as a project CSV with unit headers; the injected values are the oracle."""
    from pipeline.sensor.errormodel import SensorModelParams, TriadErrorParams, simulate_sensor
    from pipeline.sensor.recording import prediction_from_result

    prediction = prediction_from_result(app.result)
    model = SensorModelParams(
        enabled=True, seed=11, output_rate=SENSOR_RATE,
        accel=TriadErrorParams(noise_density=6e-4, bias=SENSOR_ACCEL_BIAS),
        gyro=TriadErrorParams(noise_density=2e-4, bias=SENSOR_GYRO_BIAS))
    tau = np.arange(int((prediction.t[-1] - SENSOR_OFFSET - 0.2) * SENSOR_RATE)) / SENSOR_RATE
    sim = simulate_sensor(prediction.t, prediction.values, model, sample_times=SENSOR_OFFSET + tau)
    lines = ["t[s],fx[m/s^2],fy[m/s^2],fz[m/s^2],wx[rad/s],wy[rad/s],wz[rad/s]"]
    lines += [",".join(f"{v:.9g}" for v in row) for row in np.column_stack([tau, sim.specific_force,
                                                                          sim.angular_rate])]
    return ("\n".join(lines) + "\n").encode()


STANDSTILL_GYRO_DENSITY = 3e-4  # rad/s/√Hz


def _standstill_csv(seconds: float = 120.0, rate: float = 100.0) -> bytes:
    """The sensor at rest (level, gravity on +z of S), white noise only, seeded."""
    rng = np.random.default_rng(4)
    n = int(seconds * rate)
    values = np.tile([0.0, 0.0, 9.81, 0.0, 0.0, 0.0], (n, 1))
    values[:, :3] += rng.standard_normal((n, 3)) * 6e-4 * np.sqrt(rate)
    values[:, 3:] += rng.standard_normal((n, 3)) * STANDSTILL_GYRO_DENSITY * np.sqrt(rate)
    lines = ["t[s],fx[m/s^2],fy[m/s^2],fz[m/s^2],wx[rad/s],wy[rad/s],wz[rad/s]"]
    lines += [",".join(f"{v:.9g}" for v in row) for row in np.column_stack([np.arange(n) / rate, values])]
    return ("\n".join(lines) + "\n").encode()


def test_sensor_tab_recovers_the_injected_offset_and_bias_and_offers_the_report(app: Workbench,
                                                                                  monkeypatch) -> None:
    binding(app, "scenario", "name").handle.value = "chirp"  # motion on f_x, f_y and ω: rates about 3 axes
    assert app.wait(60) and app.error is None and app.result.rig is not None
    tab = app.sensor_tab
    assert tab.use_recording("rig recording.csv", _recording_csv(app))
    stored = tab.recording_path
    assert stored.parent.parent == app.sessions_dir / "uploads" and stored.name == "rig_recording.csv"  # sanitised
    tab.datasheet.value = "mti-g-710"
    assert tab.start()
    assert tab.wait(60) and tab.error is None, tab.status_md.content
    result = tab.result
    assert abs(result.time.offset - SENSOR_OFFSET) < 1.0 / SENSOR_RATE  # within one sample
    np.testing.assert_allclose(result.errors.gyro.bias, SENSOR_GYRO_BIAS, rtol=0.05)
    # the accelerometer bias is not recoverable from this run (gravity barely turns: a horizontal bias looks like
    # a mounting tilt) and the table says so instead of printing a wrong figure as judged
    assert all("not identifiable" in c.note for c in result.checks if c.figure.startswith("accel.bias."))
    table = tab.errors_md.content  # in the app's unit choice, SI by default: 0.004 rad/s, 2e-4 rad/s/√Hz injected
    assert "| bias (rad/s) | 0.0039" in table and "| noise density (rad/s/√Hz) | 198 × 10⁻⁶" in table  # 0.00391
    assert "(n.i.)" in table and "m/s²/√Hz" in table and "°" not in table.split("Units:")[0]
    assert app.units.set(SENSOR_UNITS.label)  # one choice for the whole app: the table follows it
    try:
        table = tab.errors_md.content
        assert "| bias (°/s) | 0.22" in table and "| noise density (°/s/√Hz) | 0.011" in table  # 0.229, 0.0115
        assert "(n.i.)" in table and "mg/√Hz" in table and "rad/s" not in table
    finally:
        app.units.set(SI.label)
    assert "`rig_*`" in tab.alignment_md.content and "ms" in tab.alignment_md.content
    overlay = tab.overlay_plots[5].data  # ω_z: prediction, recording, residual in rad/s on the run's clock
    assert len(overlay) == 4 and overlay[0].size <= 2 * sensor_tab.OVERLAY_POINTS
    # on the run's clock: the overlay starts where the recording starts in run time, and holds finite values
    assert overlay[0][0] >= SENSOR_OFFSET - 1.0 / SENSOR_RATE and overlay[0][-1] <= app.result.clik.t[-1]
    assert all(np.all(np.isfinite(column)) for column in overlay)
    assert not tab.allan_plots["gyro"].visible  # no static segment of ≥ 10 s in a 12 s chirp: no Allan curve
    # a standstill recording (white noise of a known density) gives the Allan deviation: σ(τ) = N/√τ
    assert tab.use_recording("still.csv", _standstill_csv(), standstill=True) and tab.use_standstill.value
    assert tab.start() and tab.wait(60) and tab.error is None, tab.status_md.content
    assert "still.csv" in tab.allan_note.content and str(app.sessions_dir) not in tab.errors_md.content
    allan = [terms.noise_density for terms in tab.result.noise["gyro"]]
    np.testing.assert_allclose(allan, STANDSTILL_GYRO_DENSITY, rtol=0.10)
    tau, x = tab.allan_plots["gyro"].data[:2]
    assert tab.allan_plots["gyro"].visible and "datasheet N/√τ" in [s["label"] for s in tab.allan_plots["gyro"].series]
    rad_per_s = x  # the plot is in the app's unit choice: SI
    np.testing.assert_allclose(rad_per_s[tau <= 1.0] * np.sqrt(tau[tau <= 1.0]), STANDSTILL_GYRO_DENSITY, rtol=0.15)
    sent = _capture_downloads(app, monkeypatch)
    assert tab.send_report() and sent[0][0] == "rig_recording_sensor_report.html"
    assert sent[0][1].startswith(b"<!DOCTYPE html>") or b"<html" in sent[0][1][:200]



def test_sensor_tab_bad_recording_gives_one_line_and_no_result(app: Workbench) -> None:
    tab = app.sensor_tab
    assert tab.use_recording("broken.csv", b"t,fx,fy,fz,wx,wy,wz\n0,1,2,3,4,5,6\n0.01,1,2,oops,4,5,6\n")
    assert tab.start() and tab.wait(30)
    assert tab.result is None and tab.error is not None
    assert "\n" not in tab.error and "Traceback" not in tab.error
    assert "broken.csv" in tab.error and str(tab.recording_path) not in tab.error
    assert tab.status_md.content.startswith("**not analysed:**")
    assert tab.download.disabled and not tab.send_report()
    original = sensor_tab.MAX_UPLOAD_BYTES
    try:
        sensor_tab.MAX_UPLOAD_BYTES = 5
        assert not tab.use_recording("huge.csv", b"0123456789")
        assert "upload limit" in tab.error
    finally:
        sensor_tab.MAX_UPLOAD_BYTES = original


def test_virtual_sensor_toggle_adds_sim_output_in_datasheet_units(app: Workbench) -> None:
    assert app.result.sensor is None
    panel = app.tune.error_model_panel
    noise = binding(app, "sensor", "gyro", "noise_density")
    assert noise.handle.label == "gyro noise density (°/s/√Hz)" and not noise.handle.visible  # hidden while off
    binding(app, "sensor", "enabled").handle.value = True
    assert app.wait(60) and app.error is None
    assert app.result.params.sensor.enabled and app.result.sensor is not None
    assert app.result.sensor.shape == (app.result.clik.t.size, 6) and noise.handle.visible
    binding(app, "sensor", "accel", "bias", 2).handle.value = 10.0  # mg
    assert app.wait(60) and app.error is None
    assert app.result.params.sensor.accel.bias[2] == pytest.approx(10e-3 * 9.80665)
    # 10 mg on the sensor's z: the simulated output's mean offset from the ideal one (noise zero) is that bias
    ideal = app.result.rig.imu.specific_force[:, 2]
    assert np.mean(app.result.sensor[:, 2] - ideal) == pytest.approx(10e-3 * 9.80665, rel=1e-6)
    panel.preset.value = "Xsens MTi-G-710"
    panel.apply_preset()
    assert app.wait(60) and app.error is None
    sensor = app.result.params.sensor
    assert sensor.gyro.noise_density == pytest.approx(0.01 * np.pi / 180)  # 0.01 °/s/√Hz (MTi-300 datasheet)
    assert sensor.accel.bias[2] == pytest.approx(10e-3 * 9.80665)  # the typed bias stays
    assert noise.handle.value == pytest.approx(0.01)
    path = app.sessions.export("virtual sensor", draft=True)  # sessions keep it
    assert json.loads(path.read_text())["params"]["sensor"]["enabled"] is True
    binding(app, "sensor", "enabled").handle.value = False
    assert app.wait(60) and app.result.sensor is None and not noise.handle.visible
    assert app.sessions.load(path) and app.wait(60)
    assert app.result.params.sensor.enabled and noise.handle.visible and noise.handle.value == pytest.approx(0.01)
    noise.handle.value = 50.0  # refused in words, not clamped
    assert app.error is not None and "gyro noise density 50 °/s/√Hz is outside 0–10 °/s/√Hz" in app.error
    assert app.state["sensor"]["gyro"]["noise_density"] == pytest.approx(0.01 * np.pi / 180)
# ------------------------------------------------------------------ room to move, mounting, arm replay (issue 13)

# traction on the UR5 (6 s): the default neutral pose is short of forward travel (+x limited by the arm's reach)
TRACTION_UR5 = dataclasses.replace(
    ParameterSet(), scenario=dataclasses.replace(ParameterSet().scenario, name="traction", duration=6.0),
    robot=dataclasses.replace(ParameterSet().robot, name="ur5"),
)


def test_fit_neutral_pose_gives_more_room_and_the_run_recomputes_from_it(tmp_path: Path) -> None:
    from pipeline.kinematics.robots import load_robot
    from pipeline.kinematics.room import room_to_move
    from pipeline.runner import controller_rate_scenario, scenario_from_params
    from pipeline.washout.modes import accel_washout

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    app = build_workbench(server, TRACTION_UR5, sessions_dir=tmp_path / "sessions")
    try:
        assert app.wait(60) and app.result is not None and app.result.room is not None
        assert "+122 (reach)" in app.tune.room_panel.room_md.content  # Results → Room to move (this run)
        panel = app.tune.room_panel
        assert panel.start_fit() and panel.wait(60) and app.wait(60)
        fitted_q = app.state["robot"]["neutral_q"]
        assert fitted_q is not None and app.result.params.robot.neutral_q == tuple(fitted_q)
        # oracle: the room reports of the default and the fitted pose computed directly from the pipeline
        params = TRACTION_UR5
        motion = accel_washout(controller_rate_scenario(scenario_from_params(params), params), params.accel_washout)
        robot = load_robot("ur5")
        before = room_to_move(robot, motion, params.thresholds)
        after = room_to_move(robot, motion, params.thresholds, neutral_q=fitted_q)
        assert before.worst_margin < 0.13 and after.worst_margin > before.worst_margin + 0.02
        # the run was recomputed from the fitted pose: the CLIK starts there and the run's room report is its own
        np.testing.assert_allclose(app.result.robot.neutral_q, fitted_q, atol=1e-12)
        np.testing.assert_allclose(app.result.clik.q[0], fitted_q, atol=1e-6)
        assert app.result.room.worst_margin == pytest.approx(after.worst_margin, abs=1e-9)
        table = panel.table_md.content
        assert "| +x | 38 | +122 (reach) | ≥ +150 |" in table and "**after**" in table
        # back to the default pose, then a fitted pose is dropped when the robot changes
        panel.back_to_default()
        assert app.wait(60) and app.state["robot"]["neutral_q"] is None
        np.testing.assert_allclose(app.result.robot.neutral_q, robot.neutral_q)
        assert panel.start_fit() and panel.wait(60) and app.wait(60) and app.state["robot"]["neutral_q"]
        binding(app, "robot", "name").handle.value = "ur10"
        assert app.state["robot"]["name"] == "ur10" and app.state["robot"]["neutral_q"] is None
        assert app.wait(60) and app.error is None, app.status.content
    finally:
        app.close()
        server.stop()


def test_sensor_mounting_round_trips_through_a_saved_session(app: Workbench) -> None:
    mounting = binding(app, "scenario", "mounting")
    assert mounting.handle.value == "carbody" and "carbody" in app.tune.room_panel.mounting_md.content
    mounting.handle.value = "bogie frame"  # tilt-step has no suspension model: refused in words
    assert app.wait(60) and "has no suspension model" in app.error
    assert "only carbody applies" in app.tune.room_panel.mounting_md.content
    short = dataclasses.replace(SHORT.scenario, name="turnout", duration=6.0, mounting="bogie")
    app.set_params(dataclasses.replace(SHORT, scenario=short))
    assert mounting.handle.value == "bogie frame"
    assert "bogie modes at 5–10 Hz" in app.tune.room_panel.mounting_md.content
    assert app.wait(60) and app.error is None, app.status.content
    assert app.result.scenario.info["mounting"]["value"] == "bogie"
    path = app.sessions.export("mounted", draft=True)
    assert path is not None and json.loads(path.read_text())["params"]["scenario"]["mounting"] == "bogie"
    mounting.handle.value = "axle box"
    assert app.state["scenario"]["mounting"] == "axlebox"
    assert app.sessions.load(path) and mounting.handle.value == "bogie frame"
    assert app.state["scenario"]["mounting"] == "bogie"
    assert app.wait(60) and app.result.params.scenario.mounting == "bogie"


def test_the_arm_replays_the_predicted_on_rig_joints(app: Workbench, monkeypatch) -> None:
    result = app.result
    assert result.rig is not None and result.rig.model is not None  # the SMART SiX default rig model
    sent: list[np.ndarray] = []
    monkeypatch.setattr(app.view._urdf, "update_cfg", lambda cfg: sent.append(np.array(cfg)))
    order = app.view._index_map
    k = int(np.searchsorted(result.clik.t, 3.0))
    app.playback.seek(float(result.clik.t[k]))
    np.testing.assert_array_equal(sent[-1], result.rig.actual[k][order])
    # pre-compensated: the command leads, the predicted motion lags it back onto the ideal one — three arrays
    assert np.max(np.abs(result.rig.actual[k] - result.rig.command[k])) > 1e-4
    # the sensor box follows the arm shown (oracle: forward kinematics of the predicted joints)
    placement = result.robot.sensor_placement(result.rig.actual[k])
    np.testing.assert_allclose(app.view.sensor.position, placement.translation, atol=1e-9)
    for label, expected in (("ideal (CLIK solution)", result.clik.q), ("command sent to the robot",
                                                                        result.rig.command)):
        app.tune.room_panel.arm.value = label
        np.testing.assert_array_equal(sent[-1], expected[k][order])
    # a value no option holds (a client can send one) is refused and put back, the arm keeps its source
    app.tune.room_panel.arm.value = "nonsense"
    assert app.tune.room_panel.arm.value == "command sent to the robot" and app.view.joints == "command"
    mounting = binding(app, "scenario", "mounting").handle
    mounting.value = "roof"
    assert mounting.value == "carbody" and app.state["scenario"]["mounting"] == "carbody"


def test_cached_bode_is_the_bode_of_the_parameters_asked() -> None:
    """The Bode cache (keyed by the frozen washout parameters) gives what an uncached evaluation on the same grid
    gives, a changed cutoff gives another curve, and the shared arrays cannot be written to."""
    base = ParameterSet().accel_washout
    moved = dataclasses.replace(base, translation_x=dataclasses.replace(base.translation_x, cutoff_hz=1.7))
    for washout in (base, moved, base):
        cached, fresh = plots.bode_data(washout), plots.bode_data(washout, plots.BODE_HZ.copy())
        for (c_arrays, c_labels), (f_arrays, f_labels) in zip(cached, fresh, strict=True):
            assert c_labels == f_labels
            for c, f in zip(c_arrays, f_arrays, strict=True):
                np.testing.assert_array_equal(c, f)
    assert not np.array_equal(plots.bode_data(base)[0][0][1], plots.bode_data(moved)[0][0][1])
    with pytest.raises(ValueError):
        plots.bode_data(base)[0][0][1][0] = 0.0
