"""Issue 15, pipeline and CLI side: memory budget, garbage never passes, the input's own Nyquist, session names,
no tracebacks, epoch time stamps, one run per output folder, strict types, short messages.

Each test is one case of the issue (numbered as there) and fails on the code before it.
"""

from __future__ import annotations

import dataclasses
import json
import threading
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pipeline
from app.cli import main
from pipeline.errors import InputError, ParameterError, WorkbenchError
from pipeline.evaluation.metrics import MetricsParams, signal_metrics, verdict
from pipeline.files.params import ParameterSet, params_from_dict, params_to_dict, save_params
from pipeline.files.sessions import load_session, session_path
from pipeline.scenario.csvio import load_csv, save_csv
from pipeline.scenario.runs import Scenario, make_scenario

SHORT = dataclasses.replace(
    ParameterSet(), scenario=dataclasses.replace(ParameterSet().scenario, name="tilt-step", duration=12.0)
)


def with_value(path: tuple[str, ...], value: Any) -> dict[str, Any]:
    data = params_to_dict(SHORT)
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def csv_of(tmp_path: Path, name: str, scenario: Scenario) -> Path:
    path = tmp_path / name
    save_csv(scenario, path)
    return path


@pytest.fixture(scope="module")
def tilt() -> Scenario:
    return make_scenario("tilt-step", sample_rate=500.0, duration=12.0)


# ------------------------------------------------------------------------------------- case 3: memory budget


@pytest.mark.parametrize(("name", "rate", "duration"), [("traction", 500.0, 86_400.0), ("service-hour", 1e5, None)])
def test_runs_beyond_the_memory_budget_are_refused_before_anything_is_built(name: str, rate: float,
                                                                            duration: float | None) -> None:
    params = dataclasses.replace(
        SHORT, scenario=dataclasses.replace(SHORT.scenario, name=name, sample_rate=rate, duration=duration)
    )
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match="memory budget"):
            pipeline.run(params=params)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50e6  # refused up front, not after generating gigabytes


def test_parameter_and_session_files_are_read_with_a_size_limit(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    tracemalloc.start()
    try:
        code, _, err = cli(capsys, "run", "--scenario", "tilt-step", "--params", "/dev/zero", "--out",
                           str(tmp_path / "out"))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert code == 2 and err.count("\n") == 1 and peak < 20e6, err
    big = tmp_path / "big.json"
    big.write_text(json.dumps({"params": params_to_dict(SHORT), "name": "x" * 2_000_000}))
    with pytest.raises(ParameterError, match="larger than"):
        load_session(big)


def test_a_csv_with_more_rows_than_the_budget_is_refused_while_reading(tmp_path: Path, tilt: Scenario,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    import pipeline.scenario.csvio as csvio

    path = csv_of(tmp_path, "rows.csv", tilt)
    monkeypatch.setattr(csvio, "MAX_INPUT_SAMPLES", 1000)  # the real bound is 4 M rows: same code path, smaller file
    with pytest.raises(InputError, match="memory budget"):
        load_csv(path)


# ------------------------------------------------------------------------------------ case 4: garbage passes


@pytest.mark.parametrize("value", [float("inf"), "inf", 2.5, 1e300])
def test_thresholds_are_finite_with_upper_bounds(value: Any) -> None:
    with pytest.raises(ParameterError, match="thresholds.max_nrmse"):
        params_from_dict(with_value(("thresholds", "max_nrmse"), value))


def test_infinity_and_nan_literals_in_a_file_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "garbage_pass.json"
    path.write_text(json.dumps(params_to_dict(SHORT)).replace('"max_nrmse": 0.1', '"max_nrmse": Infinity'))
    assert "Infinity" in path.read_text()
    with pytest.raises(ParameterError, match="Infinity"):
        pipeline.load_params(path)


def test_a_nan_metric_is_a_failure() -> None:
    result = pipeline.run(params=SHORT)
    channels = dict(result.metrics.channels)
    channels["fx"] = dataclasses.replace(channels["fx"], nrmse=float("nan"), rms_error=float("nan"))
    judged = verdict("accel", channels, result.metrics.joints, result.params.thresholds, result.params.metrics)
    assert not judged.passed and any(f.startswith("fx:") and "not finite" in f for f in judged.failures)


def test_a_welch_segment_longer_than_the_run_does_not_make_coherence_one() -> None:
    """Oracle: y = x + n with x, n independent white noise of equal power has coherence 1/2 at every frequency."""
    rng = np.random.default_rng(7)
    rate, n = 100.0, 3000  # 30 s
    x = rng.standard_normal((n, 6))
    y = x + rng.standard_normal((n, 6))
    params = MetricsParams(segment=100.0, trim=0.0, band_hz=40.0, band_low_hz=0.0)
    channels, _ = signal_metrics(x, y, rate, params)
    coherence = [channels[name].mean_coherence for name in channels]
    assert all(0.3 < c < 0.7 for c in coherence), coherence


@pytest.mark.parametrize(("column", "value"), [(1, 1e300), (6, 1e300), (6, 1e160)])
def test_a_huge_sample_is_refused_with_its_line(tmp_path: Path, tilt: Scenario, column: int, value: float) -> None:
    data = np.column_stack([tilt.t, tilt.specific_force, tilt.angular_rate])
    data[3000, column] = value
    path = tmp_path / "huge.csv"
    save_csv(Scenario("huge", data[:, 0], data[:, 1:4], data[:, 4:7], description=""), path)
    with pytest.raises(InputError, match="line 3002"):
        load_csv(path)


# ------------------------------------------------------------------------------- case 5: the input's Nyquist


def test_an_under_sampled_input_is_not_judged_above_its_nyquist(tmp_path: Path) -> None:
    slow = make_scenario("tilt-step", sample_rate=1.0, duration=200.0)  # Nyquist 0.5 Hz
    path = csv_of(tmp_path, "slow.csv", slow)
    path.write_text(path.read_text().replace("t,", "t[s],", 1))  # a stated unit: 1 s steps are meant
    with pytest.raises(ParameterError, match="Nyquist frequency 0.5 Hz"):  # the 0.8 Hz cutoffs, then the band
        pipeline.run(str(path), SHORT)
    data = params_to_dict(SHORT)
    for block in ("translation_x", "translation_y", "translation_z", "tilt_x", "tilt_y"):
        data["accel_washout"][block]["cutoff_hz"] = 0.1
    data["accel_washout"]["drift_cutoff_hz"] = 0.01
    with pytest.raises(ParameterError, match=r"metrics\.band_hz: 10 Hz is not below the Nyquist frequency 0\.5 Hz"):
        pipeline.run(str(path), params_from_dict(data))


def test_a_cutoff_exactly_at_nyquist_is_called_not_below_it() -> None:
    from pipeline.washout.modes import check_sample_rate

    with pytest.raises(ParameterError) as refused:
        check_sample_rate(SHORT.accel_washout, 2 * SHORT.accel_washout.translation_x.cutoff_hz)
    assert "not below the Nyquist" in str(refused.value) and "above" not in str(refused.value)


def test_the_report_states_the_inputs_own_rate(tmp_path: Path) -> None:
    from pipeline.files.export import report_dict

    path = csv_of(tmp_path, "r250.csv", make_scenario("tilt-step", sample_rate=250.0, duration=12.0))
    report = report_dict(pipeline.run(str(path), SHORT))
    assert report["scenario"]["sample_rate"] == pytest.approx(250.0)


# ------------------------------------------------------------------------------------ case 6: session names


@pytest.mark.parametrize("name", ["default", "default.json", "default.draft", "Default.draft.json"])
def test_no_export_can_take_the_default_sessions_name(tmp_path: Path, name: str) -> None:
    with pytest.raises(ParameterError, match="reserved"):
        session_path(name, directory=tmp_path)


def test_a_doubled_draft_suffix_cannot_make_a_validated_set_that_a_draft_overwrites(tmp_path: Path) -> None:
    validated = session_path("y.draft.draft", directory=tmp_path)
    assert validated.name == "y.json"
    assert session_path("y", draft=True, directory=tmp_path) != validated


@pytest.mark.parametrize("change", [{"kind": "something else"}, {"surprise": 1}])
def test_a_session_with_a_wrong_kind_or_extra_keys_is_refused(tmp_path: Path, change: dict[str, Any]) -> None:
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"kind": "washout-workbench session", "params": params_to_dict(SHORT), **change}))
    with pytest.raises(ParameterError):
        load_session(path)


# ----------------------------------------------------------------------------- case 7: exit 2, not tracebacks


def _nested(depth: int) -> str:
    return "[" * depth + "]" * depth


@pytest.mark.parametrize(
    "text",
    [
        _nested(200_000),
        json.dumps(params_to_dict(SHORT)).replace('"seed": 0', '"seed": ' + "9" * 5000),
        json.dumps(params_to_dict(SHORT)).replace('"segment": 10.0', '"segment": Infinity'),
        json.dumps(with_value(("metrics", "band_hz"), 1e-8)).replace('"band_low_hz": 0.2', '"band_low_hz": 0'),
    ],
    ids=["deep nesting", "5000 digits", "segment Infinity", "band_hz 1e-8"],
)
def test_bad_parameter_files_exit_2_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str) -> None:
    params = tmp_path / "bad.json"
    params.write_text(text)
    code, _, err = cli(capsys, "run", "--scenario", "tilt-step", "--params", str(params), "--out", str(tmp_path / "o"))
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1 and len(err) < 400, err


def test_gyro_mode_with_a_huge_rate_exits_2(tmp_path: Path, tilt: Scenario, capsys: pytest.CaptureFixture[str]) -> None:
    rate = tilt.angular_rate.copy()
    rate[3000, 2] = 1e160
    path = csv_of(tmp_path, "spin.csv", Scenario("spin", tilt.t, tilt.specific_force, rate, description=""))
    code, _, err = cli(capsys, "run", "--scenario", str(path), "--mode", "gyro", "--out", str(tmp_path / "o"))
    assert code == 2 and err.count("\n") == 1, err


# ------------------------------------------------------------------------------------- case 8: epoch stamps


def test_epoch_time_stamps_are_taken_relative(tmp_path: Path, tilt: Scenario) -> None:
    epoch = Scenario("epoch", tilt.t + 1.7e9, tilt.specific_force, tilt.angular_rate, description="")
    result = pipeline.run(str(csv_of(tmp_path, "epoch.csv", epoch)), SHORT)
    assert result.clik.t[0] == 0.0 and result.scenario.duration == pytest.approx(tilt.duration, abs=1e-3)


# ------------------------------------------------------------------------------------ case 9: one --out folder


def test_two_runs_into_one_folder_never_mix_their_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import pipeline.files.export as export

    result_a = pipeline.run(params=SHORT)
    result_b = pipeline.run(params=dataclasses.replace(
        SHORT, scenario=dataclasses.replace(SHORT.scenario, duration=10.0)))
    out = tmp_path / "out"
    inside, release = threading.Event(), threading.Event()
    real = export._write_csv

    def slow_write(*args: Any, **kwargs: Any) -> None:  # A pauses after its first file, like a delayed sync
        real(*args, **kwargs)
        if threading.current_thread().name == "A":
            inside.set()
            release.wait(10)

    monkeypatch.setattr(export, "_write_csv", slow_write)
    errors: list[BaseException] = []
    thread = threading.Thread(target=lambda: export.write_outputs(result_a, out), name="A")
    thread.start()
    assert inside.wait(10)
    try:
        export.write_outputs(result_b, out)
    except WorkbenchError as exc:
        errors.append(exc)
    release.set()
    thread.join(600)  # A still writes its other files: under load (2 cores, load 18) that took more than 20 s
    assert not thread.is_alive()
    report = json.loads((out / "report.json").read_text())
    last_t = float((out / "joints.csv").read_text().strip().splitlines()[-1].split(",")[0])
    assert last_t == pytest.approx(report["scenario"]["duration"], abs=0.01)  # joints.csv and report.json: one run
    assert errors and "another run" in str(errors[0])


# ------------------------------------------------------------------------------------- case 10: strict types


@pytest.mark.parametrize(
    ("path", "value"),
    [
        (("accel_washout", "translation_x", "order"), True),
        (("accel_washout", "translation_x", "gain"), True),
        (("accel_washout", "translation_x", "order"), "2"),
        (("accel_washout", "translation_x", "order"), 2.0),
        (("accel_washout", "translation_x", "cutoff_hz"), "0.8"),
        (("scenario", "resample"), "yes"),
        (("scenario", "resample"), 1),
        (("scenario", "seed"), "3"),
    ],
)
def test_wrong_types_are_refused(path: tuple[str, ...], value: Any) -> None:
    with pytest.raises(ParameterError, match=".".join(path)):
        params_from_dict(with_value(path, value))


def test_an_integer_is_a_fine_float() -> None:
    params = params_from_dict(with_value(("accel_washout", "translation_x", "cutoff_hz"), 1))
    assert params.accel_washout.translation_x.cutoff_hz == 1.0


# ----------------------------------------------------------------------------------- case 11: odds and ends


def test_a_huge_header_gives_a_short_message(tmp_path: Path) -> None:
    path = tmp_path / "wide.csv"
    path.write_text("API_KEY=" + "x" * 1_000_000 + ",fx\n1,2\n")
    with pytest.raises(InputError) as refused:
        load_csv(path)
    assert len(str(refused.value)) < 300


def test_no_runtime_warnings_around_the_one_line_result(tmp_path: Path, tilt: Scenario,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    force = tilt.specific_force.copy()
    force[3000, 0] = 1e300  # overflowed the squares of the metrics: RuntimeWarning ×11 around the result
    path = csv_of(tmp_path, "over.csv", Scenario("over", tilt.t, force, tilt.angular_rate, description=""))
    with _no_python_warnings():
        code, out, err = cli(capsys, "run", "--scenario", str(path), "--out", str(tmp_path / "o"), "--quiet")
    assert "RuntimeWarning" not in err and err.count("\n") <= 1 and code in (0, 2, 3), err


class _no_python_warnings:  # noqa: N801
    """Fail if a warning escapes to Python's warning machinery (what prints them around the result)."""

    def __enter__(self) -> None:
        import warnings

        self._catch = warnings.catch_warnings(record=True)
        self._seen = self._catch.__enter__()
        warnings.simplefilter("always")

    def __exit__(self, *exc: object) -> None:
        self._catch.__exit__(*exc)
        runtime = [w for w in self._seen if issubclass(w.category, RuntimeWarning)]
        assert not runtime, [str(w.message) for w in runtime]


def test_an_empty_out_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = cli(capsys, "run", "--scenario", "tilt-step", "--out", "")
    assert code == 2 and "--out" in err
    assert not (tmp_path / "report.json").exists()


def test_parameter_files_round_trip_under_the_strict_rules(tmp_path: Path) -> None:
    save_params(SHORT, tmp_path / "p.json")
    assert pipeline.load_params(tmp_path / "p.json") == SHORT


def test_a_zero_translation_gain_with_the_complementary_roll_off_runs() -> None:
    """Found by bench/fuzz_inputs.py: gain 0 made the roll-off lead index a one-coefficient numerator (IndexError)."""
    data = with_value(("accel_washout", "translation_y", "gain"), 0.0)
    data["accel_washout"]["tilt_rolloff"] = 2
    with _no_python_warnings():  # and no 0/0 in the filter design (a zero numerator)
        result = pipeline.run(params=params_from_dict(data))
    assert np.all(np.isfinite(result.imu.specific_force))


def test_a_shortened_welch_segment_is_said_in_the_verdict() -> None:
    result = pipeline.run(params=SHORT)  # 12 s, 8 s judged: the 10 s default segment cannot give 7 averages
    assert any(w.startswith("metrics.segment 10 s shortened to 2 s") for w in result.metrics.verdict.warnings)
