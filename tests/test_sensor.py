"""The sensor under test (issue 11): import, alignment, error estimation, Allan deviation, report, error model.

Oracles: the injected values of a recording simulated from an analytic run (tests/sensor_fixtures.py, not the
pipeline), the closed-form Allan deviation of white noise σ/√(f_s τ), hand-written MT Manager files.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).parent))
from sensor_fixtures import known_run  # noqa: E402

from pipeline.errors import InputError, WorkbenchError  # noqa: E402
from pipeline.sensor.allan import allan_deviation, local_slopes, noise_terms  # noqa: E402
from pipeline.sensor.analysis import analyse  # noqa: E402
from pipeline.sensor.datasheets import PRESETS, load_datasheet, sensor_model_preset  # noqa: E402
from pipeline.sensor.errormodel import SensorModelParams, TriadErrorParams, simulate_sensor  # noqa: E402
from pipeline.sensor.recording import Prediction, Recording, load_prediction, load_recording  # noqa: E402

RATE = 400.0
OFFSET = 3.2  # s, run time of the recording's first sample
PPM = 150.0  # recording clock fast by this
MOUNT = (0.03, -0.02, 0.05)  # rad
MODEL = SensorModelParams(
    enabled=True, seed=3, output_rate=RATE, mount_rpy=MOUNT,
    accel=TriadErrorParams(noise_density=6e-4, bias=(0.05, -0.03, 0.08), scale_factor=(0.01, -0.008, 0.012)),
    gyro=TriadErrorParams(noise_density=2e-4, bias=(0.004, -0.002, 0.003), scale_factor=(-0.01, 0.007, 0.009)),
)


def _simulated_recording(model: SensorModelParams = MODEL, rate: float = RATE, seconds: float = 54.0,
                         run_seconds: float = 60.0):
    t, x = known_run(duration=run_seconds, rest=20.0)
    tau = np.arange(int(seconds * rate)) / rate
    sim = simulate_sensor(t, x, model, sample_times=OFFSET + tau / (1.0 + PPM * 1e-6))
    recording = Recording(tau, sim.specific_force, sim.angular_rate, rate, "simulated", "csv")
    return Prediction(t, x, "rep", "known run"), recording


@pytest.fixture(scope="module")
def round_trip():
    prediction, recording = _simulated_recording(seconds=84.0, run_seconds=90.0)
    return analyse(prediction, recording, load_datasheet("mti-g-710"))


def test_round_trip_recovers_time_offset_and_clock_drift(round_trip):
    assert abs(round_trip.time.offset - OFFSET) < 1.0 / RATE  # within one sample (measured: ~0.1 ms)
    assert abs(round_trip.time.clock_ppm - PPM) < 10.0


def test_round_trip_recovers_mounting_rotation_within_a_tenth_of_a_degree(round_trip):
    error = Rotation.from_matrix(round_trip.errors.rotation).inv() * Rotation.from_euler("xyz", MOUNT)
    assert np.degrees(error.magnitude()) < 0.1
    assert round_trip.rotation_deg == pytest.approx(np.degrees(Rotation.from_euler("xyz", MOUNT).magnitude()),
                                                    abs=0.1)


@pytest.mark.parametrize("sensor", ["accel", "gyro"])
def test_round_trip_recovers_bias_scale_and_noise(round_trip, sensor):
    injected = getattr(MODEL, sensor)
    triad = round_trip.errors.triad(sensor)
    np.testing.assert_allclose(triad.bias, injected.bias, rtol=0.05)
    np.testing.assert_allclose(triad.scale_factor, injected.scale_factor, rtol=0.05)
    # the stated 1σ standard errors are honest: every error within 4σ
    assert np.all(np.abs(triad.bias - injected.bias) < 4 * triad.bias_stderr)
    assert np.all(np.abs(triad.scale_factor - injected.scale_factor) < 4 * np.diag(triad.matrix_stderr))
    np.testing.assert_allclose(triad.noise_density, injected.noise_density, rtol=0.10)
    allan = [terms.noise_density for terms in round_trip.noise[sensor]]  # static segment of the run
    np.testing.assert_allclose(allan, injected.noise_density, rtol=0.10)


def test_round_trip_report_files(round_trip, tmp_path):
    from pipeline.sensor.report import write_report

    paths = write_report(round_trip, tmp_path)
    data = json.loads(paths["json"].read_text())
    assert data["prediction"]["channels"] == "rep"
    assert data["alignment"]["rotation_deg"] == pytest.approx(round_trip.rotation_deg)
    page = paths["html"].read_text()
    assert page.count("<svg") >= 6 + 2 + 2  # overlay per axis, spectra, Allan
    assert "<script" not in page and "http://" not in page.replace('xmlns="http://www.w3.org/2000/svg"', "")
    # issue 21, item 4: the noise-density convention is stated in both (two-sided PSD level = σ/√f_s, IEEE 952)
    assert "two-sided" in data["noise_density_convention"] and "σ/√f_s" in data["noise_density_convention"]
    assert "two-sided" in page and "IEEE Std 952" in page


def test_allan_deviation_of_white_noise_follows_minus_half_slope():
    rate, sigma = 200.0, 0.03
    samples = np.random.default_rng(7).standard_normal(400_000) * sigma
    curve = allan_deviation(samples, rate)
    short = curve.tau <= curve.tau[-1] / 30  # enough clusters for a few-% estimate
    expected = sigma / np.sqrt(rate * curve.tau[short])  # closed form for white noise
    np.testing.assert_allclose(curve.adev[short], expected, rtol=0.06)
    slope = np.polyfit(np.log(curve.tau[short]), np.log(curve.adev[short]), 1)[0]
    assert slope == pytest.approx(-0.5, abs=0.03)
    assert np.all(np.abs(local_slopes(curve)[short] + 0.5) < 0.1)
    assert noise_terms(curve).noise_density == pytest.approx(sigma / math.sqrt(rate), rel=0.03)


def test_bias_instability_model_gives_the_allan_floor():
    """The Gauss–Markov stand-in is scaled so that the Allan floor reads back as the injected B (±25 %)."""
    b = 1e-4
    model = SensorModelParams(enabled=True, seed=1, accel=TriadErrorParams(bias_instability=b,
                                                                            bias_correlation_time=5.0))
    t = np.arange(0, 1500.0, 0.02)
    sim = simulate_sensor(t, np.tile([0, 0, 9.81, 0, 0, 0], (t.size, 1)), model)
    terms = noise_terms(allan_deviation(sim.specific_force[:, 0], 50.0))
    peak = allan_deviation(sim.specific_force[:, 0], 50.0).adev.max()
    assert peak == pytest.approx(0.664 * b, rel=0.25)
    assert terms.noise_density is None or terms.noise_density < 1e-5  # no white noise injected


def _xsens_text(rows: int = 600, start_stf: int = 2**32 - 3000, start_counter: int = 65_530, drop=(200, 201),
                extra: bool = True, empty_at: int | None = None) -> str:
    rate = 100.0
    lines = ["// Start Time: 2026-12-13 10:00:00", "// Update Rate: 100.0Hz", "// Filter Profile: general(39.1)",
             "// Option Flags: none", ""]
    head = ["PacketCounter", "SampleTimeFine"] + (["Year", "Quat_q0"] if extra else []) + \
        ["Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z"] + (["Mag_X", "Roll"] if extra else [])
    lines.append("\t".join(head))
    rng = np.random.default_rng(0)
    for k in range(rows):
        if k in drop:
            continue
        stf = (start_stf + k * int(1e4 / rate)) % 2**32
        counter = (start_counter + k) % 65_536
        acc = [0.01 * math.sin(k / 7), 0.02, 9.81 + 0.001 * rng.standard_normal()]
        gyr = [0.05 * math.sin(k / 11), 0.0, 0.001]
        cells = [str(counter), str(stf)] + (["2026", "1.0"] if extra else []) + \
            [f"{v:.6f}" for v in acc + gyr] + (["0.3", "1.5"] if extra else [])
        if empty_at == k:
            cells[-4 if extra else -3] = ""
        lines.append("\t".join(cells) + "\t")  # MT Manager ends rows with the delimiter
    return "\n".join(lines) + "\n"


def test_mt_manager_file_with_gaps_wraps_and_extra_columns(tmp_path):
    path = tmp_path / "MT_012345_000.txt"
    path.write_text(_xsens_text(empty_at=300))
    rec = load_recording(path)
    assert rec.format == "xsens"
    assert rec.n == 600 - 2 - 1
    assert rec.sample_rate == pytest.approx(100.0)
    assert np.all(np.diff(rec.t) > 0)  # SampleTimeFine wrapped at 2³² after 3000 ticks: undone
    assert rec.t[-1] == pytest.approx(5.99)  # 599 steps of 10 ms, gaps included
    gaps = [(g.missing, round(g.time, 3)) for g in rec.gaps]
    assert (2, 2.02) in gaps  # the two dropped packets, found from PacketCounter across its 65 535 wrap
    assert any("dropped" in w for w in rec.warnings)  # the row with an empty Gyr cell
    assert rec.specific_force[0, 2] == pytest.approx(9.81, abs=0.01)


def test_mt_manager_sample_time_fine_day_wrap(tmp_path):
    """MTi 10/100-series: SampleTimeFine wraps after one day (864 000 000 ticks), not at 2³²."""
    text = _xsens_text(start_stf=0, drop=(), extra=False)
    lines = text.splitlines()
    data_start = lines.index(next(x for x in lines if x.startswith("PacketCounter"))) + 1
    for i in range(data_start, len(lines)):
        cells = lines[i].split("\t")
        k = i - data_start
        cells[1] = str((864_000_000 - 2000 + k * 100) % 864_000_000)
        lines[i] = "\t".join(cells)
    path = tmp_path / "day.txt"
    path.write_text("\n".join(lines) + "\n")
    rec = load_recording(path, "xsens")
    np.testing.assert_allclose(np.diff(rec.t), 0.01, atol=1e-9)


def _bad(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


BAD_XSENS = {
    "no Acc columns": (lambda t: t.replace("Acc_X", "Foo_X"), "missing Acc_X"),
    "no time base": (lambda t: t.replace("SampleTimeFine", "Stamp").replace("PacketCounter", "Counter"),
                     "no time base"),
    "text in a number cell": (lambda t: t.replace("9.81", "9,81x", 1), "is not a number"),
    "truncated last line": (lambda t: t.rstrip("\n").rsplit("\t", 9)[0] + "\n", "truncated"),
    "duplicated packet": (lambda t: _duplicate_row(t), "repeated"),
    "acceleration in g": (lambda t: _scale_column(t, "Acc_Z", 1 / 9.81), "looks like g"),
    "rate in deg/s": (lambda t: _scale_column(t, "Gyr_X", 57.3 * 40), "looks like deg/s"),
    "header only": (lambda t: "\n".join(t.splitlines()[:6]) + "\n", "no data rows"),
}


def _columns(text: str) -> tuple[list[str], int]:
    lines = text.splitlines()
    index = next(i for i, x in enumerate(lines) if x.startswith("PacketCounter"))
    return lines, index


def _duplicate_row(text: str) -> str:
    lines, index = _columns(text)
    lines.insert(index + 10, lines[index + 10])
    return "\n".join(lines) + "\n"


def _scale_column(text: str, name: str, factor: float) -> str:
    lines, index = _columns(text)
    column = lines[index].split("\t").index(name)
    for i in range(index + 1, len(lines)):
        cells = lines[i].split("\t")
        cells[column] = f"{float(cells[column]) * factor:.6f}"
        lines[i] = "\t".join(cells)
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("case", sorted(BAD_XSENS))
def test_every_bad_mt_manager_file_has_its_own_one_line_message(tmp_path, case):
    mutate, expected = BAD_XSENS[case]
    path = _bad(tmp_path, "bad.txt", mutate(_xsens_text(extra=True, drop=())))
    with pytest.raises(InputError) as info:
        load_recording(path, "xsens")
    message = str(info.value)
    assert expected in message and "\n" not in message and "bad.txt" in message


def test_bad_recordings_and_inputs_other_than_mt_manager(tmp_path):
    messages = []
    cases = [
        (lambda: load_recording(tmp_path / "missing.txt"), "not found"),
        (lambda: load_recording(_bad(tmp_path, "a.csv", "t,fx,fy,fz,wx,wy\n" + "0,0,0,9.8,0,0\n" * 20)),
         "missing wz"),
        (lambda: load_prediction(tmp_path), "no imu.csv"),
        (lambda: load_datasheet("no-such-sensor"), "neither a preset"),
        (lambda: load_datasheet(_bad(tmp_path, "d.json", '{"name": "x", "gyro": {"noise": 1}}')), "unknown key"),
        (lambda: load_datasheet(_bad(tmp_path, "e.json", '{"name": "x", "accel": {"range": -1}}')), "accel.range"),
    ]
    for call, expected in cases:
        with pytest.raises(WorkbenchError) as info:
            call()
        messages.append(str(info.value))
        assert expected in str(info.value) and "\n" not in str(info.value)
    assert len(set(messages)) == len(messages)


def test_a_recording_of_another_run_is_refused():
    prediction, recording = _simulated_recording(seconds=30.0)
    unrelated = dataclasses.replace(recording, angular_rate=np.random.default_rng(1).standard_normal((recording.n, 3))
                                    * 0.01, specific_force=np.tile([0, 0, 9.81], (recording.n, 1))
                                    + np.random.default_rng(2).standard_normal((recording.n, 3)) * 0.01)
    with pytest.raises(InputError, match="does not match"):
        analyse(prediction, unrelated)


def test_datasheet_presets_carry_a_source_for_every_value():
    for name, sheet in PRESETS.items():
        for sensor in ("accel", "gyro"):
            spec = getattr(sheet, sensor)
            for key, value in dataclasses.asdict(spec).items():
                if value is not None:
                    assert f"{sensor}.{key}" in sheet.sources, (name, sensor, key)
    model = sensor_model_preset("asm330lhh")
    assert model.enabled and model.accel.lsb == pytest.approx(4 * 9.80665 / 2**15)


def test_cli_sensor_test_end_to_end_and_bad_input(tmp_path, capsys):
    from app.cli import main

    prediction, recording = _simulated_recording(rate=100.0, seconds=50.0)
    run = tmp_path / "run"
    run.mkdir()
    header = "t," + ",".join(f"rep_{c}" for c in ("fx", "fy", "fz", "wx", "wy", "wz"))
    np.savetxt(run / "imu.csv", np.column_stack([prediction.t, prediction.values]), delimiter=",", header=header,
               comments="", fmt="%.10g")
    csv = tmp_path / "rec.csv"
    np.savetxt(csv, np.column_stack([recording.t, recording.values]), delimiter=",", header="t,fx,fy,fz,wx,wy,wz",
               comments="", fmt="%.9g")
    out = tmp_path / "out"
    assert main(["sensor-test", "--run", str(run), "--recording", str(csv), "--datasheet", "asm330lhh",
                 "--out", str(out), "--quiet"]) == 0
    data = json.loads((out / "sensor_report.json").read_text())
    assert abs(data["alignment"]["offset_s"] - OFFSET) < 0.01
    assert (out / "sensor_report.html").stat().st_size > 10_000
    capsys.readouterr()
    assert main(["sensor-test", "--run", str(run), "--recording", str(tmp_path / "nope.txt"), "--out",
                 str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "not found" in err and "\n" not in err


def test_error_model_in_the_parameter_set_adds_sim_columns(tmp_path):
    """Off by default; on, imu.csv gains sim_* = the reproduced signal through the sensor: the difference has the
    injected bias as mean and N·√(rate) as standard deviation (independent closed forms)."""
    from pipeline.files.export import write_outputs
    from pipeline.files.params import ParameterSet, params_from_dict, params_to_dict
    from pipeline.runner import StagedPipeline

    base = ParameterSet()
    assert base.sensor.enabled is False
    density, bias = 1e-3, (0.02, -0.01, 0.03)
    data = params_to_dict(base)
    data["scenario"].update(name="tilt-step", duration=6.0)
    data["sensor"].update(enabled=True, seed=5, accel={"noise_density": density, "bias": list(bias)})
    params = params_from_dict(data)
    result = StagedPipeline(retain=False).run(params)
    paths = write_outputs(result, tmp_path)
    header = paths["imu"].read_text().splitlines()[0].split(",")
    assert header[-6:] == ["sim_fx", "sim_fy", "sim_fz", "sim_wx", "sim_wy", "sim_wz"]
    felt = result.rig.imu if result.rig is not None else result.imu  # the sensor feels the motion on the rig
    difference = result.sensor[:, :3] - felt.specific_force
    np.testing.assert_allclose(difference.mean(axis=0), bias, atol=4 * density * math.sqrt(500) / math.sqrt(3000))
    np.testing.assert_allclose(difference.std(axis=0), density * math.sqrt(500.0), rtol=0.05)
    np.testing.assert_allclose(result.sensor[:, 3:], felt.angular_rate, rtol=0, atol=1e-12)  # no gyro errors
    with pytest.raises(WorkbenchError, match="sensor.accel.noise"):
        data["sensor"]["accel"]["noise"] = 1.0
        params_from_dict(data)


def test_anti_alias_filter_delay_shows_as_time_offset():
    """A causal anti-alias filter delays the output by its group delay: the alignment must find the injected
    offset minus that delay (oracle: the analogue Butterworth's low-frequency group delay √2/ω_c, order 2)."""
    cutoff = 40.0
    model = dataclasses.replace(MODEL, anti_alias_hz=cutoff, anti_alias_order=2)
    prediction, recording = _simulated_recording(model, seconds=40.0)
    result = analyse(prediction, recording)
    delay = math.sqrt(2.0) / (2 * math.pi * cutoff)  # 5.6 ms, 2.25 samples at 400 Hz
    assert abs(result.time.offset - (OFFSET - delay)) < 0.5 / RATE


def test_prediction_prefers_the_rig_channels(tmp_path):
    t = np.arange(100) / 100.0
    rep = np.tile([0.0, 0.0, 9.81, 0.0, 0.0, 0.0], (100, 1))
    rig = rep + 1.0
    names = ("fx", "fy", "fz", "wx", "wy", "wz")
    header = ",".join(["t", *(f"rep_{c}" for c in names), *(f"rig_{c}" for c in names)])
    np.savetxt(tmp_path / "imu.csv", np.column_stack([t, rep, rig]), delimiter=",", header=header, comments="")
    prediction = load_prediction(tmp_path)
    assert prediction.channels == "rig"
    np.testing.assert_array_equal(prediction.values, rig)
    np.savetxt(tmp_path / "imu.csv", np.column_stack([t, rep]), delimiter=",",
               header=",".join(["t", *(f"rep_{c}" for c in names)]), comments="")
    assert load_prediction(tmp_path).channels == "rep"


def test_an_unexcited_axis_is_reported_as_not_identifiable():
    """With gravity always on z and no tilt, the accelerometer's z bias and z scale factor cannot be told apart:
    the report must say so rather than judge them (both are in the verdict as not judged)."""
    rate = 500.0
    t = np.arange(int(40 * rate)) / rate
    x = np.zeros((t.size, 6))
    x[:, 0] = 0.5 * np.sin(2 * np.pi * 0.7 * t)
    x[:, 1] = 0.3 * np.sin(2 * np.pi * 1.1 * t + 0.4)
    x[:, 2] = 9.81
    x[:, 5] = 0.3 * np.sin(2 * np.pi * 0.2 * t)
    model = dataclasses.replace(MODEL, mount_rpy=(0.0, 0.0, 0.0))
    tau = np.arange(int(35 * RATE)) / RATE
    sim = simulate_sensor(t, x, model, sample_times=2.0 + tau)
    result = analyse(Prediction(t, x, "rep", "flat"), Recording(tau, sim.specific_force, sim.angular_rate, RATE,
                                                                 "flat", "csv"), load_datasheet("asm330lhh"))
    checks = {c.figure: c for c in result.checks}
    for figure in ("accel.bias.z", "accel.scale_factor_error.z"):
        assert "not identifiable" in checks[figure].note and checks[figure].passed is None
    assert "not identifiable" not in checks["accel.scale_factor_error.x"].note


def test_standstill_recording_gives_noise_density_and_random_walk():
    """White noise N and rate random walk K on a standstill: the Allan curve is √(N²/τ + K²τ/3) (IEEE 952
    Annex C); the analysis must read N and K back and put the floor where that closed form has its minimum."""
    density, walk, rate = 2e-4, 2e-5, 100.0
    model = SensorModelParams(enabled=True, seed=11, gyro=TriadErrorParams(noise_density=density, random_walk=walk))
    t = np.arange(0, 4000.0, 1.0 / rate)
    still = simulate_sensor(t, np.tile([0, 0, 9.81, 0, 0, 0], (t.size, 1)), model)
    standstill = Recording(t, still.specific_force, still.angular_rate, rate, "still", "csv")
    prediction, recording = _simulated_recording(seconds=40.0)
    result = analyse(prediction, recording, None, standstill)
    assert result.allan_source.startswith("standstill recording")
    tau_min = math.sqrt(3.0) * density / walk  # d/dτ (N²/τ + K²τ/3) = 0
    floor = math.sqrt(density**2 / tau_min + walk**2 * tau_min / 3.0)
    for terms in result.noise["gyro"]:
        assert terms.noise_density == pytest.approx(density, rel=0.10)
        assert terms.random_walk == pytest.approx(walk, rel=0.30)
        assert terms.bias_instability * 0.664 == pytest.approx(floor, rel=0.25)
        assert terms.bias_instability_tau == pytest.approx(tau_min, rel=0.6)


def test_virtual_sensor_input_prefers_the_rig_prediction():
    from types import SimpleNamespace

    from pipeline.runner import sensor_input

    imu = SimpleNamespace(specific_force=np.zeros((4, 3)), angular_rate=np.ones((4, 3)))
    np.testing.assert_array_equal(sensor_input(imu), np.hstack([np.zeros((4, 3)), np.ones((4, 3))]))
    rig = SimpleNamespace(reproduced=np.full((4, 6), 2.0))
    np.testing.assert_array_equal(sensor_input(imu, rig), rig.reproduced)


@pytest.fixture(scope="module")
def one_axis_run():
    """The built-in tilt-step run (40 s, accel mode): the motion excites one axis only (a pitch tilt: f_x and
    ω_y); the recording is simulated from its rig prediction with the error model (offset, rotation, bias,
    scale, noise; clock drift 0 — it cannot be observed on this run, the estimate must not invent one)."""
    from pipeline.files.params import ParameterSet, params_from_dict, params_to_dict
    from pipeline.runner import StagedPipeline, sensor_input

    data = params_to_dict(ParameterSet())
    data["scenario"].update(name="tilt-step", duration=40.0)
    data["mode"] = "accel"
    run = StagedPipeline(retain=False).run(params_from_dict(data))
    t, x = np.asarray(run.imu.t), sensor_input(run.imu, run.rig)
    rate, offset = 200.0, 2.0
    tau = np.arange(int((38.0 - offset) * rate)) / rate
    sim = simulate_sensor(t, x, dataclasses.replace(MODEL, output_rate=rate, seed=5), sample_times=offset + tau)
    recording = Recording(tau, sim.specific_force, sim.angular_rate, rate, "tilt-step simulated", "csv")
    return analyse(Prediction(t, x, "rig", "tilt-step"), recording, load_datasheet("mti-g-710")), offset, rate


def test_one_axis_run_fixes_the_unobservable_clock_rate_and_finds_the_offset(one_axis_run, tmp_path):
    """Measured before the fix: clock −88 917 ppm reported and used, offset 12 ms (2.4 samples) off."""
    from pipeline.sensor.report import write_report

    result, offset, rate = one_axis_run
    assert not result.time.drift_observable
    assert result.time.clock_ppm == 0.0  # fixed, not estimated
    assert abs(result.time.offset - offset) < 1.0 / rate  # within one sample (measured after the fix: 0.04 ms)
    assert any("clock rate not observable" in w and "fixed at 0 ppm" in w for w in result.warnings)
    paths = write_report(result, tmp_path)
    data = json.loads(paths["json"].read_text())
    assert data["alignment"]["clock_ppm"] is None and "not estimated" in data["alignment"]["clock_ppm_note"]
    assert "not estimated" in paths["html"].read_text()


def test_one_axis_run_gates_every_estimated_figure_by_identifiability(one_axis_run, tmp_path):
    """The gyroscope sees ω_y only: its three columns of A cannot be told apart (every cross-axis term and scale
    factor unidentifiable), nor can the accelerometer's cross-axis terms of the inputs that stay constant. Before
    the fix accel.cross_axis.max was reported as 4.4 rad with no mark; the gyro biases (constant offsets on a
    zero-mean excited rate) stay identifiable and near the injected values."""
    from app.sensor_tab import error_table
    from pipeline.sensor.report import write_report

    result, _, _ = one_axis_run
    checks = {c.figure: c for c in result.checks}
    for name in ("accel", "gyro"):
        assert "not identifiable" in checks[f"{name}.cross_axis.max"].note
        assert checks[f"{name}.cross_axis.max"].passed is None
    data = json.loads(write_report(result, tmp_path)["json"].read_text())
    gyro = data["errors"]["gyro"]
    assert all(v == "not identifiable" for i, row in enumerate(gyro["cross_axis_rad"]) for j, v in enumerate(row)
               if i != j)
    assert gyro["scale_factor_error"] == ["not identifiable"] * 3
    assert not any(gyro["identifiable"]["scale_factor_error"])
    np.testing.assert_allclose(gyro["bias"], MODEL.gyro.bias, rtol=0.05)  # identified: numbers
    accel = data["errors"]["accel"]
    assert "not identifiable" in [v for row in accel["cross_axis_rad"] for v in row]
    page = (tmp_path / "sensor_report.html").read_text()
    assert page.count("not identifiable") >= 9
    table = error_table(result)
    misalignment = [line for line in table.splitlines() if line.startswith("| misalignment")]
    assert len(misalignment) == 2 and all(line.count("(n.i.)") == 3 for line in misalignment)


def test_one_axis_run_keeps_the_gravity_and_rate_rotation_and_flags_it(one_axis_run, tmp_path, monkeypatch,
                                                                      capsys):
    """Oracle: the injected mounting rotation MOUNT (3.53°). Measured before the fix: the joint fit traded the
    rotation against cross-axis terms the run cannot identify — 62° off, no mark. After: the gravity/rate estimate
    (gyro bias removed) is kept, 0.39° off, flagged with a 1σ that covers the error."""
    import pipeline.sensor.analysis as analysis_module
    from app.cli import main
    from app.sensor_tab import alignment_markdown
    from pipeline.sensor.report import write_report

    result, _, _ = one_axis_run
    error = np.degrees((Rotation.from_matrix(result.errors.rotation).inv() * Rotation.from_euler("xyz", MOUNT))
                       .magnitude())
    assert error < 0.5
    assert result.rotation_basis == "from gravity and rates only; cross-axis not separable on this run"
    assert result.rotation_sigma_deg is not None and error <= result.rotation_sigma_deg < 2.0
    data = json.loads(write_report(result, tmp_path)["json"].read_text())
    assert data["alignment"]["rotation_basis"] == result.rotation_basis
    assert data["alignment"]["rotation_sigma_deg"] == pytest.approx(result.rotation_sigma_deg)
    assert "cross-axis not separable on this run" in (tmp_path / "sensor_report.html").read_text()
    assert "cross-axis not separable on this run" in alignment_markdown(result)
    monkeypatch.setattr(analysis_module, "analyse_files", lambda *a, **k: result)
    assert main(["sensor-test", "--run", str(tmp_path), "--recording", str(tmp_path / "x.csv"),
                 "--out", str(tmp_path / "cli")]) == 0
    assert "mounting rotation from gravity and rates only" in capsys.readouterr().out


def test_well_excited_run_keeps_the_joint_rotation(round_trip):
    assert round_trip.rotation_basis == "joint fit with bias, scale factor and cross-axis terms"
    assert round_trip.rotation_flag is None


def test_bias_in_sensor_axes_is_recovered_in_sensor_axes_on_a_well_excited_run():
    """A recording made by hand (not by the pipeline's simulator): the analytic run seen through a large mounting
    rotation R (sensor → S, 77°), y = Rᵀx + b with a known bias b in the sensor's own axes, plus seeded noise.
    The estimate must give b back in sensor axes; a bias taken in S instead (R b, or Rᵀb) is 0.1–0.3 m/s² away
    on this mounting, 20× the tolerance."""
    t, x = known_run(duration=60.0, rest=20.0)
    rate, offset = 200.0, 2.5
    mount = Rotation.from_euler("xyz", [0.5, -0.4, 1.1])
    bias = {"accel": np.array([0.15, -0.10, 0.20]), "gyro": np.array([0.010, -0.020, 0.015])}
    tau = np.arange(int(54.0 * rate)) / rate
    x_at = np.column_stack([np.interp(offset + tau, t, x[:, i]) for i in range(6)])
    rng = np.random.default_rng(22)
    accel = mount.inv().apply(x_at[:, :3]) + bias["accel"] + rng.normal(0.0, 0.005, (tau.size, 3))
    gyro = mount.inv().apply(x_at[:, 3:]) + bias["gyro"] + rng.normal(0.0, 0.002, (tau.size, 3))
    result = analyse(Prediction(t, x, "rep", "known run"), Recording(tau, accel, gyro, rate, "by hand", "csv"))
    assert abs(result.time.offset - offset) < 1.0 / rate
    error = Rotation.from_matrix(result.errors.rotation).inv() * mount
    assert np.degrees(error.magnitude()) < 0.1
    for sensor, tolerance in (("accel", 0.01), ("gyro", 0.001)):
        estimated = result.errors.triad(sensor).bias
        np.testing.assert_allclose(estimated, bias[sensor], atol=tolerance, err_msg=sensor)
        for wrong in (mount.apply(bias[sensor]), mount.inv().apply(bias[sensor])):  # the bias in S
            assert np.linalg.norm(estimated - wrong) > 10 * tolerance


def test_a_refinement_that_walks_off_the_run_is_a_one_line_refusal(monkeypatch):
    """Was ``ValueError: zero-size array`` from deep inside the fit (seen with a bias taken in the wrong frame):
    an offset refinement that moves every sample outside the run now ends in an InputError naming the file."""
    import pipeline.sensor.analysis as analysis_module

    refine = analysis_module.refine_time_alignment

    def walks_off(time, *args, **kwargs):
        refined = refine(time, *args, **kwargs)
        return dataclasses.replace(refined, offset=refined.offset + 1000.0)

    monkeypatch.setattr(analysis_module, "refine_time_alignment", walks_off)
    prediction, recording = _simulated_recording()
    with pytest.raises(InputError) as info:
        analyse(prediction, recording)
    message = str(info.value)
    assert message.startswith("simulated: fewer than 100 samples overlap the run after the time refinement")
    assert "\n" not in message


def test_a_bad_cell_is_reported_at_its_line_of_the_file(tmp_path):
    """The line number a message names is the file's own (1-based, header and comment lines counted)."""
    lines = _xsens_text(extra=True, drop=()).splitlines()
    header = next(i for i, x in enumerate(lines) if x.startswith("PacketCounter"))
    target = header + 37  # 0-based index of a data line; the file's line number is one more
    cells = lines[target].split("\t")
    cells[lines[header].split("\t").index("Acc_Z")] = "abc"
    lines[target] = "\t".join(cells)
    path = _bad(tmp_path, "bad.txt", "\n".join(lines) + "\n")
    with pytest.raises(InputError, match=rf"bad\.txt: line {target + 1}, column 'Acc_Z': 'abc' is not a number"):
        load_recording(path, "xsens")


def test_report_plot_stays_on_its_canvas_with_one_legend_row_per_series():
    """Every plotted point inside the SVG's width × height, and the legend labels on separate rows."""
    import re

    from pipeline.sensor.report import _svg_plot

    x = np.linspace(0.0, 10.0, 50)
    series = [(x, np.sin(x), "predicted", "#1f77b4"), (x, np.cos(x), "measured", "#d62728:"),
              (x, 0.5 * x - 2.0, "residual", "#2ca02c")]
    svg = _svg_plot(series, title="t", xlabel="x", ylabel="y", width=620, height=240)
    for points in re.findall(r'points="([^"]+)"', svg):
        xy = np.array([[float(v) for v in p.split(",")] for p in points.split()])
        assert xy[:, 0].min() >= 0 and xy[:, 0].max() <= 620 and xy[:, 1].min() >= 0 and xy[:, 1].max() <= 240
    legend_y = [float(y) for y, label in re.findall(r'<text x="[^"]+" y="([^"]+)" text-anchor="end" fill="[^"]+">'
                                                    r'(\w+)</text>', svg)]
    assert len(legend_y) == 3 and len(set(legend_y)) == 3


def test_static_segments_are_the_still_seconds_placed_by_hand() -> None:
    """At 100 Hz: moving 0–3 s, still 3–9 s, moving 9–11 s, still 11–13 s (too short), moving to 15 s: one
    segment, samples [300, 900), wherever in the record it lies; windows of 1 s."""
    from pipeline.sensor.alignment import static_segments

    t = np.arange(1500) / 100.0
    rng = np.random.default_rng(24)
    values = np.zeros((t.size, 6))
    values[:, 2] = 9.81
    moving = (t < 3.0) | ((t >= 9.0) & (t < 11.0)) | (t >= 13.0)
    values[moving, 3:] = 0.05 * np.sin(2 * np.pi * 1.3 * t[moving])[:, None]
    values[moving, :3] += rng.normal(0.0, 0.05, (int(moving.sum()), 3))
    values[~moving, :3] += rng.normal(0.0, 2e-4, (int((~moving).sum()), 3))
    assert static_segments(t, values) == [(300, 900)]
    assert static_segments(t, values, min_length=2.0) == [(300, 900), (1100, 1300)]


def test_stated_static_segments_are_whole_quiet_windows_of_the_run(round_trip):
    """The report's static segments (start, stop) s: whole 1-s windows of the prediction, so start on a whole
    second and stop the last sample before one (the stop index is exclusive), and the run is at rest (rate below
    2e-3 rad/s) at every sample between; the known run rests for its first 20 s."""
    t, values = round_trip.prediction.t, round_trip.prediction.values
    dt = float(t[1] - t[0])
    assert round_trip.static and round_trip.static[0][0] == 0.0 and round_trip.static[0][1] >= 20.0 - dt - 1e-9
    for start, stop in round_trip.static:
        assert start == pytest.approx(round(start), abs=1e-9)
        assert stop + dt == pytest.approx(round(stop + dt), abs=1e-9)
        inside = (t >= start) & (t <= stop)
        assert np.abs(values[inside, 3:]).max() < 2e-3


def test_error_model_output_by_hand_mount_matrix_bias_saturation_quantisation():
    """y = Q(sat((I + K)·R_mᵀ·x + b₀)) for a constant input, every term worked out by hand (noise-free):
    R_m = Rz(90°), so R_mᵀ·[1, 2, 3] = [2, −1, 3]; K from ``scale_factor`` (diagonal) and ``cross_axis``
    (K_xy K_xz K_yx K_yz K_zx K_zy); sat() clips at ``range`` before Q() rounds to ``lsb`` (the z axis shows the
    order: 3.44 clipped to 2.95, then 2.95/0.2 = 14.75 → 15 counts = 3.0)."""
    t = np.arange(100) / 100.0
    ideal = np.tile([1.0, 2.0, 3.0, 0.1, 0.2, 0.3], (t.size, 1))
    accel = TriadErrorParams(bias=(0.5, 0.0, -0.5), scale_factor=(0.1, 0.2, 0.3),
                             cross_axis=(0.01, 0.02, 0.03, 0.04, 0.05, 0.06), range=2.95, lsb=0.2)
    model = SensorModelParams(enabled=True, mount_rpy=(0.0, 0.0, math.pi / 2), accel=accel)
    sim = simulate_sensor(t, ideal, model)
    # A·[2, −1, 3] = [2.2 − 0.01 + 0.06, 0.06 − 1.2 + 0.12, 0.10 − 0.06 + 3.9] = [2.25, −1.02, 3.94]; + b₀
    # = [2.75, −1.02, 3.44]; clipped at 2.95: [2.75, −1.02, 2.95]; in counts of 0.2: [13.75, −5.1, 14.75]
    np.testing.assert_allclose(sim.specific_force, np.tile([2.8, -1.0, 3.0], (t.size, 1)), atol=1e-12)
    np.testing.assert_allclose(sim.angular_rate, np.tile([0.2, -0.1, 0.3], (t.size, 1)), atol=1e-12)  # R_mᵀ·ω
    np.testing.assert_array_equal(sim.t, t)
    assert sim.sample_rate == pytest.approx(100.0)
    # a negative excursion saturates at −range
    low = simulate_sensor(t, -10.0 * ideal, dataclasses.replace(model, accel=TriadErrorParams(range=4.0)))
    np.testing.assert_allclose(low.specific_force[0], [-4.0, 4.0, -4.0], atol=1e-12)  # R_mᵀ·[−10, −20, −30]


def test_error_model_samples_at_its_own_rate_and_holds_onto_the_grid():
    """output_rate 25 Hz on a 100 Hz grid: samples at t₀ + k/25 of the (linear) input, exactly; white noise of
    density N has the per-sample σ = N·√(output rate) (not the input rate); on the grid, each time holds the latest
    sample at or before it (zero-order hold: value(t) = ⌊25 t⌋/25 for the input f_x = t)."""
    from pipeline.sensor.errormodel import simulate_on_grid

    t = np.arange(400) / 100.0
    ideal = np.zeros((t.size, 6))
    ideal[:, 0] = t
    model = SensorModelParams(enabled=True, output_rate=25.0)
    sim = simulate_sensor(t, ideal, model)
    np.testing.assert_allclose(sim.t, np.arange(100) / 25.0, atol=1e-12)  # ⌊3.99·25⌋ + 1 = 100 samples
    np.testing.assert_allclose(sim.specific_force[:, 0], sim.t, atol=1e-12)
    assert sim.sample_rate == 25.0
    held = simulate_on_grid(t, ideal, model)
    np.testing.assert_allclose(held[:, 0], np.floor(25.0 * t + 1e-9) / 25.0, atol=1e-12)
    density = 1e-3
    long_t = np.arange(40_000) / 100.0
    noisy = simulate_sensor(long_t, np.zeros((long_t.size, 6)), SensorModelParams(
        enabled=True, seed=2, output_rate=25.0, gyro=TriadErrorParams(noise_density=density)))
    np.testing.assert_allclose(noisy.angular_rate.std(axis=0), density * 5.0, rtol=0.03)  # 10 000 samples
    np.testing.assert_array_equal(noisy.specific_force, 0.0)


def test_error_model_anti_alias_filter_gain_and_nyquist_check():
    """The anti-alias filter is a Butterworth of the stated order and cutoff, started settled: a constant input
    passes unchanged from the first sample, the gain at the cutoff is 1/√2 (any order) and at twice the cutoff
    1/√(1 + 2^(2n)) (closed form |H(jω)|² = 1/(1 + (ω/ω_c)^(2n))); a cutoff at the input Nyquist frequency is
    refused naming the field."""
    from pipeline.errors import ParameterError
    from pipeline.sensor.errormodel import check_model

    rate = 1000.0
    t = np.arange(int(20 * rate)) / rate
    constant = np.tile([0.3, -0.2, 9.81, 0.01, 0.02, -0.03], (t.size, 1))
    model = SensorModelParams(enabled=True, anti_alias_hz=10.0, anti_alias_order=3)
    np.testing.assert_allclose(simulate_sensor(t, constant, model).specific_force, constant[:, :3], atol=1e-9)
    tail = t > 10.0
    for frequency, gain in ((10.0, 1 / math.sqrt(2)), (20.0, 1 / math.sqrt(1 + 2.0**6))):
        ideal = np.zeros((t.size, 6))
        ideal[:, 3] = np.sin(2 * np.pi * frequency * t)
        out = simulate_sensor(t, ideal, model).angular_rate[tail, 0]
        # the digital filter is designed on the bilinear transform's prewarped cutoff: a few ‰ from analogue here
        assert math.sqrt(2.0) * out.std() == pytest.approx(gain, rel=0.01)
    check_model(dataclasses.replace(model, anti_alias_hz=499.0), rate)
    with pytest.raises(ParameterError, match=r"sensor\.anti_alias_hz.*500 Hz"):
        check_model(dataclasses.replace(model, anti_alias_hz=500.0), rate)


def test_coarse_time_alignment_alone_finds_offset_and_clock_rate_past_a_rest():
    """The correlation stage alone (before the Gauss–Newton refinement that ``analyse`` adds), on the known run
    sampled exactly at t = 3.2 s + τ/(1 + 150 ppm), the recording starting in the run's 20 s rest: the offset within
    2 ms (a tenth of the 20 ms correlation grid) and the clock rate within 60 ppm (1 ms over the 73 s between the
    first and last window centres is 14 ppm). Before the flat-window check the rest window's correlation was
    rounding noise (peak 1.2e16) and gave 0.11 s and −1778 ppm."""
    from pipeline.sensor.alignment import estimate_time_alignment

    t, x = known_run(duration=90.0, rest=20.0)
    tau = np.arange(int(84 * RATE)) / RATE
    run_time = OFFSET + tau / (1.0 + PPM * 1e-6)
    y = np.column_stack([np.interp(run_time, t, x[:, i]) for i in range(6)])
    time = estimate_time_alignment(tau, y, t, x)
    assert time.drift_observable and len(time.windows) == 8
    assert abs(time.offset - OFFSET) < 2e-3
    assert abs(time.clock_ppm - PPM) < 60.0
    assert all(c <= 1.0 + 1e-9 for _, _, c in time.windows)  # Pearson coefficients
    assert time.windows[0][2] < 0.5 and all(c > 0.99 for _, _, c in time.windows[1:])  # the rest cannot match
    np.testing.assert_allclose(time.run_time(tau[[0, -1]]), [time.offset, time.offset + tau[-1] / (1 + time.clock_ppm
                                                                                                    * 1e-6)])


def test_time_refinement_is_exact_in_one_step_on_a_linear_prediction():
    """On a prediction linear in time, x(t) = c·t + d, the Gauss–Newton step y − x(t) ≈ ẋ·(d₀ + d₁τ) is exact:
    from offset 3.25 s and 0 ppm it lands on 3.2 s and 150 ppm (any channel weights); with the drift not
    observable the clock rate stays at 0 ppm and only the offset moves (exact when the truth is 0 ppm)."""
    from pipeline.sensor.alignment import TimeAlignment, refine_time_alignment

    pred_t = np.arange(0.0, 100.0, 0.01)
    slopes = np.array([0.1, -0.2, 0.05, 0.01, 0.02, -0.03])
    pred = pred_t[:, None] * slopes + np.arange(6.0)
    tau = np.arange(0.0, 80.0, 0.05)
    weights = np.arange(1.0, 7.0)

    def measured(offset, ppm):
        return (offset + tau / (1.0 + ppm * 1e-6))[:, None] * slopes + np.arange(6.0)

    start = TimeAlignment(3.25, 0.0, 0.9, (), True)
    refined = refine_time_alignment(start, tau, measured(OFFSET, PPM), pred_t, pred, weights)
    assert refined.offset == pytest.approx(OFFSET, abs=1e-9)
    assert refined.clock_ppm == pytest.approx(PPM, abs=1e-4)
    assert (refined.peak_correlation, refined.drift_observable) == (0.9, True)
    fixed = refine_time_alignment(TimeAlignment(3.25, 0.0, 0.9, (), False), tau, measured(OFFSET, 0.0), pred_t,
                                  pred, weights)
    assert fixed.offset == pytest.approx(OFFSET, abs=1e-9) and fixed.clock_ppm == 0.0


def test_correlation_peak_is_the_vertex_of_the_parabola_through_its_neighbours():
    from pipeline.sensor.alignment import _peak

    k = np.arange(10.0)
    assert _peak(-((k - 3.3) ** 2)) == pytest.approx((3.3, -0.09))  # a parabola: its vertex exactly
    assert _peak(-((k - 6.8) ** 2)) == pytest.approx((6.8, -0.04))
    assert _peak(k) == (9.0, 9.0)  # at the end: no neighbour on one side, the index itself
    assert _peak(-k) == (0.0, 0.0)


def test_initial_rotation_from_gravity_at_rest_and_rate_vectors_is_exact_on_exact_vectors():
    """y = Rᵀ·x exactly: Wahba's solution is R itself, whether from gravity at rest and the rates above the
    threshold, or (no rest, every rate below the threshold) from all the force and rate vectors."""
    from pipeline.sensor.alignment import initial_rotation

    truth = Rotation.from_euler("xyz", MOUNT).as_matrix()
    t, x = known_run(duration=40.0, rest=10.0)
    rest = t < 10.0

    def in_sensor_axes(values):  # rows: y = Rᵀ x for both triads
        return np.hstack([values[:, :3] @ truth, values[:, 3:] @ truth])

    np.testing.assert_allclose(initial_rotation(x, in_sensor_axes(x), rest), truth, atol=1e-9)
    slow = x[~rest].copy()
    slow[:, 3:] *= 0.01 / np.abs(slow[:, 3:]).max()  # every rate below the 0.02 rad/s threshold
    no_rest = np.zeros(len(slow), bool)
    np.testing.assert_allclose(initial_rotation(slow, in_sensor_axes(slow), no_rest), truth, atol=1e-9)
    # with a rest, only gravity there and the rate vectors count: forces while moving (here spoilt, as a lever arm
    # or a bad prediction would) do not move the answer
    spoilt = in_sensor_axes(x)
    spoilt[~rest, :3] += np.random.default_rng(3).normal(0.0, 2.0, (np.count_nonzero(~rest), 3))
    np.testing.assert_allclose(initial_rotation(x, spoilt, rest), truth, atol=1e-9)


def _exact_sensor_errors():
    """A, b per triad and R (sensor → S) with every term non-zero, for the noise-free estimation tests. The A are
    symmetric: a skew part common to both would be a rotation, which the estimate carries in R by convention."""
    rotation = Rotation.from_euler("xyz", MOUNT).as_matrix()
    accel = np.eye(3) + np.array([[0.01, 0.002, -0.001], [0.002, -0.008, 0.0015], [-0.001, 0.0015, 0.012]])
    gyro = np.eye(3) + np.array([[-0.01, 0.001, 0.002], [0.001, 0.007, -0.001], [0.002, -0.001, 0.009]])
    return rotation, {"accel": (accel, np.array([0.05, -0.03, 0.08])), "gyro": (gyro, np.array([4e-3, -2e-3, 3e-3]))}


def test_error_estimate_is_exact_on_a_noise_free_recording_and_its_correction_inverts_it():
    """y = A·Rᵀ·x + b exactly (no noise) on the well-excited known run: the least squares and Wahba iterations
    land on R, A and b to rounding level, the residual is ~0, and ``corrected_in_s`` maps y back onto x."""
    from pipeline.sensor.estimation import corrected_in_s, estimate_errors

    rotation, errors = _exact_sensor_errors()
    t, x = known_run(duration=60.0, rest=12.0)
    y = np.hstack([x[:, cols] @ (rotation @ errors[name][0].T) + errors[name][1]
                   for name, cols in (("accel", slice(0, 3)), ("gyro", slice(3, 6)))])
    estimate = estimate_errors(x, y, 500.0, np.eye(3), max_iterations=30, tolerance_rad=1e-12)
    np.testing.assert_allclose(estimate.rotation, rotation, atol=1e-8)
    for name, (matrix, bias) in errors.items():
        triad = estimate.triad(name)
        np.testing.assert_allclose(triad.matrix, matrix, atol=1e-8)
        np.testing.assert_allclose(triad.bias, bias, atol=1e-8)
        np.testing.assert_allclose(triad.scale_factor, np.diag(matrix) - 1.0, atol=1e-8)
        np.testing.assert_allclose(triad.cross_axis, matrix - np.diag(np.diag(matrix)), atol=1e-8)
        assert triad.residual_rms.max() < 1e-8
        np.testing.assert_allclose(triad.peak_abs, np.abs(y[:, 0:3] if name == "accel" else y[:, 3:6]).max(axis=0))
    assert estimate.rotation_observable
    np.testing.assert_allclose(corrected_in_s(y, estimate), x, atol=1e-7)


def test_residual_band_rms_and_white_floor_of_a_spectrum_by_hand():
    """Flat PSD S on bins of 0.05 Hz: band RMS = √(S·(bins in band)·df) for (0, 0.1], (0.1, 1], (1, 10],
    (10, Nyquist] (2, 18, 180, 800 bins); the white floor is √(S̄/2) over 0.25–0.45 f_s only."""
    from pipeline.sensor.estimation import _band_rms, _white_floor

    frequency = np.arange(1001) * 0.05  # 0 … 50 Hz: f_s = 100 Hz
    psd = np.full((frequency.size, 3), 2.0) * np.array([1.0, 4.0, 9.0])
    expected = np.sqrt(np.array([2, 18, 180, 800])[:, None] * 0.05 * 2.0) * np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(_band_rms(frequency, psd), expected, rtol=1e-12)
    floor = np.full((frequency.size, 3), 100.0)
    floor[(frequency >= 25.0) & (frequency <= 45.0)] = 8.0
    np.testing.assert_allclose(_white_floor(frequency, floor, 100.0), 2.0, rtol=1e-12)


def test_prediction_is_low_passed_only_when_sampled_faster_and_interpolated_linearly():
    """The prediction at 500 Hz for a 400 Hz recording goes through a 6th-order Butterworth at 0.45·400 = 180 Hz,
    zero phase: a 10 Hz sine passes, a 190 Hz one keeps |H|² = 1/(1 + (tan(π·190/500)/tan(π·180/500))¹²) (the
    digital Butterworth's closed form, bilinear with a prewarped cutoff; filtfilt squares the gain);
    at the recording's own rate it is untouched. ``prediction_at`` interpolates linearly, clamped."""
    from pipeline.sensor.estimation import filtered_prediction, prediction_at

    t = np.arange(5000) / 500.0
    values = np.column_stack([np.sin(2 * np.pi * 10.0 * t), np.sin(2 * np.pi * 190.0 * t), *([np.zeros_like(t)] * 4)])
    filtered = filtered_prediction(t, values, 400.0)
    middle = slice(1000, 4000)
    np.testing.assert_allclose(filtered[middle, 0], values[middle, 0], atol=1e-3)
    gain = 1.0 / (1.0 + (math.tan(math.pi * 190 / 500) / math.tan(math.pi * 180 / 500)) ** 12)
    assert filtered[middle, 1].std() / values[middle, 1].std() == pytest.approx(gain, rel=0.02)
    assert filtered_prediction(t, values, 500.0) is values
    ramp = np.column_stack([t * k for k in range(1, 7)])
    np.testing.assert_allclose(prediction_at(t, ramp, np.array([-1.0, 0.0031, 5.0, 20.0])),
                               np.outer([0.0, 0.0031, 5.0, t[-1]], np.arange(1, 7)), atol=1e-12)


def test_datasheet_files_read_or_refused_in_one_line_and_the_preset_model_carries_its_figures(tmp_path):
    """A user datasheet JSON (BOM allowed) is read; a missing file, invalid JSON (line and column named) and a
    file that is not text each get their own one-line refusal; presets are case-insensitive; the model of a preset
    copies its noise density, bias instability and range, with an LSB of full scale / 2¹⁵ for the 16-bit
    ASM330LHH only, and nothing else (bias, scale, mounting zero)."""
    sheet = tmp_path / "mine.json"
    sheet.write_text('\ufeff{"name": "mine", "gyro": {"noise_density": 1e-4}}', encoding="utf-8")
    assert load_datasheet(sheet).gyro.noise_density == 1e-4
    assert load_datasheet("MTI-G-710") is PRESETS["mti-g-710"]
    with pytest.raises(InputError, match="datasheet file not found"):
        load_datasheet(tmp_path / "none.json")
    broken = tmp_path / "broken.json"
    broken.write_text('{"name": "x",\n "gyro": }')
    with pytest.raises(InputError, match=r"not valid JSON \(line 2, column 10: "):
        load_datasheet(broken)
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(InputError, match=r"cannot be read \(UnicodeDecodeError\); is it a JSON text file"):
        load_datasheet(binary)
    for name in ("mti-g-710", "asm330lhh"):
        sheet = PRESETS[name]
        model = sensor_model_preset(name, seed=4, output_rate=200.0)
        assert (model.enabled, model.seed, model.output_rate) == (True, 4, 200.0)
        for sensor in ("accel", "gyro"):
            spec, triad = getattr(sheet, sensor), getattr(model, sensor)
            assert triad.noise_density == (spec.noise_density or 0.0)
            assert triad.bias_instability == (spec.bias_instability or 0.0) and triad.range == spec.range
            assert triad.lsb == (spec.range / 2**15 if name == "asm330lhh" else 0.0)
            assert triad.bias == (0.0, 0.0, 0.0) and triad.scale_factor == (0.0, 0.0, 0.0)
        assert model.mount_rpy == (0.0, 0.0, 0.0)


def test_identifiability_gate_by_hand():
    """An estimate is identified when its 1σ error is ≤ 20 % of max(|value|, datasheet figure) or below the floor
    (1e-3 m/s² for an accelerometer bias, 1e-3 for A's terms); an infinite error never is. The report replaces
    what is not identified by "not identifiable" and keeps the masks."""
    from pipeline.sensor.analysis import NOT_IDENTIFIABLE, gated_errors_dict, identifiability
    from pipeline.sensor.datasheets import Datasheet, TriadSpec
    from pipeline.sensor.estimation import BANDS_HZ, TriadErrors

    matrix = np.eye(3) + np.array([[0.02, 0.01, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    matrix_stderr = np.array([[0.004, 0.0021, 0.0009], [0.0011, np.inf, 0.0], [0.0, 0.0, 0.0]])
    triad = TriadErrors("accel", np.array([0.05, 0.001, 0.0]), np.array([0.01, 0.0011, np.inf]), matrix,
                        matrix_stderr, np.zeros(3), np.zeros((len(BANDS_HZ), 3)), np.zeros(3), np.zeros(0),
                        np.zeros((0, 3)), np.zeros(3))
    masks = identifiability(triad)
    # bias: 0.01 ≤ 0.2·0.05; 0.0011 > max(0.2·0.001, 1e-3); inf
    assert masks["bias"].tolist() == [True, False, False]
    assert all(mask.dtype == bool for mask in masks.values())  # boolean masks (the report writes true/false)
    # A: 0.004 ≤ 0.2·0.02; 0.0021 > max(0.2·0.01, 1e-3) = 0.002; 0.0009 ≤ floor; 0.0011 > floor; inf
    expected = [[True, False, True], [False, False, True], [True, True, True]]
    assert masks["matrix"].tolist() == expected
    assert masks["scale_factor_error"].tolist() == [True, False, True]
    assert masks["cross_axis_rad"].tolist() == [[True, False, True], [False, True, True], [True, True, True]]
    sheet = Datasheet(name="s", accel=TriadSpec(bias=0.01, cross_axis=0.011))  # the datasheet sets the size
    with_sheet = identifiability(triad, sheet)
    assert with_sheet["bias"].tolist() == [True, True, False]  # 0.0011 ≤ 0.2·0.01
    assert with_sheet["matrix"][0, 1] and with_sheet["matrix"][1, 0]  # 0.0021, 0.0011 ≤ 0.2·0.011
    assert not with_sheet["matrix"][1, 1]  # an infinite error stays unidentified
    report = gated_errors_dict(triad)
    assert report["bias"] == [0.05, NOT_IDENTIFIABLE, NOT_IDENTIFIABLE]
    assert report["scale_factor_error"][1] == NOT_IDENTIFIABLE
    assert report["scale_factor_error"][0] == pytest.approx(0.02)
    assert report["identifiable"]["bias"] == [True, False, False]
    assert "1σ standard error ≤ 20 %" in report["identifiability_test"] and "0.001 m/s²" in report[
        "identifiability_test"]


def test_report_allan_plots_carry_the_datasheet_lines_by_their_closed_forms(round_trip, monkeypatch):
    """The Allan plot of each sensor draws the datasheet's white-noise line N/√τ, bias-instability floor 0.664·B
    and random-walk line K·√(τ/3) (IEEE Std 952 Annex C) over the curve's τ range; the series handed to the plot
    are checked against those closed forms."""
    from pipeline.sensor import report

    plots = []
    real = report._svg_plot
    monkeypatch.setattr(report, "_svg_plot", lambda series, **kw: plots.append((series, kw)) or real(series, **kw))
    report.report_html(round_trip)
    allan = {kw["title"].split(":")[0]: series for series, kw in plots if "Allan" in kw["title"]}
    assert set(allan) == {"accel", "gyro"}
    for name, series in allan.items():
        spec = getattr(round_trip.datasheet, name)
        lines = {label: (tau, y) for tau, y, label, _ in series if label.startswith("datasheet")}
        tau, white = lines["datasheet N/√τ"]
        curve_tau = round_trip.allan[name][0].tau
        assert tau[0] == pytest.approx(curve_tau[0]) and tau[-1] == pytest.approx(curve_tau[-1]) and tau.size == 30
        np.testing.assert_allclose(white, spec.noise_density / np.sqrt(tau), rtol=1e-12)
        if spec.bias_instability:
            np.testing.assert_allclose(lines["datasheet 0.664·B"][1], 0.664 * spec.bias_instability, rtol=1e-12)
        if spec.random_walk:
            np.testing.assert_allclose(lines["datasheet K√(τ/3)"][1], spec.random_walk * np.sqrt(tau / 3), rtol=1e-12)
        assert sum(label.startswith("datasheet") for *_, label, _ in series) == 1 + bool(spec.bias_instability) \
            + bool(spec.random_walk)


def test_window_correlation_cannot_match_a_rest_in_the_target():
    """Normalised correlation of a segment along a target that rests (constant) for its first 400 samples and then
    holds the segment at 500: the peak is there at 1 (Pearson), and over the rest the target's energy is floored
    at 1 % of the segment's, so rounding noise over a zero variance cannot win (values stay ≤ 1)."""
    from pipeline.sensor.alignment import _normalised_valid

    rng = np.random.default_rng(8)
    segment = np.column_stack([np.sin(np.linspace(0, 6 * np.pi, 200)) + 0.3 * rng.standard_normal(200),
                               np.cos(np.linspace(0, 4 * np.pi, 200))])
    target = np.vstack([np.full((400, 2), [3.0, -2.0]), rng.standard_normal((100, 2)), segment,
                        rng.standard_normal((100, 2))])
    values = _normalised_valid(target, segment)
    assert int(np.argmax(values)) == 500 and values[500] == pytest.approx(1.0, abs=1e-9)
    assert np.all(values <= 1.0 + 1e-9) and np.all(np.abs(values[:200]) < 1e-6)


def test_recording_budget_counts_samples_on_the_finer_of_its_grid_and_100_hz():
    """span·max(rate, 100 Hz) samples against the budget, stated with that rate: a 50 Hz recording spanning 10⁸ s
    is 10¹⁰ samples at 100 Hz, a 400 Hz one 4·10¹⁰ at 400 Hz; a span within the budget passes; a rate outside the
    accepted range is refused naming it."""
    from pipeline.limits import MAX_INPUT_SAMPLES
    from pipeline.sensor.recording import RATE_RANGE_HZ, check_recording_budget

    with pytest.raises(InputError, match=r"^rec: the recording spans 1e\+08 s, 1e\+10 samples at 100 Hz, above "):
        check_recording_budget("rec", 1e8, 50.0)
    with pytest.raises(InputError, match=r"^rec: the recording spans 1e\+08 s, 4e\+10 samples at 400 Hz, above "):
        check_recording_budget("rec", 1e8, 400.0)
    check_recording_budget("rec", MAX_INPUT_SAMPLES / 100.0, 50.0)  # exactly the budget
    with pytest.raises(InputError, match="above the memory budget"):
        check_recording_budget("rec", MAX_INPUT_SAMPLES / 100.0 + 1.0, 50.0)
    low, high = RATE_RANGE_HZ
    check_recording_budget("rec", 10.0, low)
    check_recording_budget("rec", 10.0, high)
    for rate in (0.99 * low, 1.01 * high, float("nan")):
        with pytest.raises(InputError, match=r"^rec: the time stamps give a sample rate of .* Hz, outside "):
            check_recording_budget("rec", 10.0, rate)


def test_sample_time_fine_wraps_only_from_below_the_wrap_point():
    """A backward SampleTimeFine step is a wrap of 2³² ticks or of one day (864·10⁶ ticks) only if the tick before it
    lies below that wrap point and undoing the wrap gives a forward step of at most 10 s: 863 999 990 → 40 is a day
    wrap (50 ticks), 2³² − 10 → 40 a 2³² wrap (50 ticks); 900 000 000 → 36 000 050 would also be 50 ticks after a
    day wrap, but a clock that wraps daily never reads 900 000 000: refused with its line."""
    from pipeline.sensor.recording import _unwrap_sample_time_fine

    lines = np.array([7, 8])
    np.testing.assert_array_equal(_unwrap_sample_time_fine(np.array([863_999_990.0, 40.0]), "f", lines), [0, 50])
    np.testing.assert_array_equal(_unwrap_sample_time_fine(np.array([2.0**32 - 10, 40.0]), "f", lines), [0, 50])
    with pytest.raises(InputError, match=r"^f: line 8, column 'SampleTimeFine': time goes back from 900000000 to "
                                         r"36000050 ticks \(not a clock wrap\)"):
        _unwrap_sample_time_fine(np.array([900_000_000.0, 36_000_050.0]), "f", lines)
    with pytest.raises(InputError, match="time repeats from 5 to 5 ticks"):
        _unwrap_sample_time_fine(np.array([5.0, 5.0]), "f", lines)
