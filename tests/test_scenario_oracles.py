"""Results of the scenario package that are computed and were never asserted (issue 22: unseen mutation score),
each against an independent oracle: hand calculations from the documented rules (EN 13803's 11.8·V²/R, the CSV
reader's stated limits), closed forms (a linear column interpolates exactly, a sine's peak and RMS), finite
differences, and invariance (a run evaluated in blocks equals the run in one block)."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from pipeline import utf8
from pipeline.errors import InputError
from pipeline.scenario import csvio, library
from pipeline.scenario import runs as scenarios
from pipeline.scenario.csvio import COLUMNS, header_cell, load_csv, save_csv
from pipeline.scenario.runs import GRAVITY, KMH, Scenario, make_scenario

HEADER = ",".join(COLUMNS)


def constant_rows(n: int = 20, dt: float = 0.01, f: tuple[float, float, float] = (0.0, 0.0, GRAVITY),
                  w: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> list[str]:
    """``n`` rows of a constant specific force and rate on the grid k·dt (every median and percentile exact)."""
    return [",".join(repr(x) for x in (k * dt, *f, *w)) for k in range(n)]


def write(tmp_path: Path, lines: list[str], name: str = "run.csv", end: str = "\n") -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + end, encoding="utf-8")
    return path


def refusal(path: Path, **kwargs) -> str:
    with pytest.raises(InputError) as caught:
        load_csv(path, **kwargs)
    return str(caught.value)


# ------------------------------------------------------------------------------------------ CSV: unit checks


@pytest.mark.parametrize(("fz", "warned"), [(4.99, True), (5.0, False), (15.0, False), (15.01, True)])
def test_a_gravity_magnitude_outside_5_to_15_m_s2_is_warned_with_its_value(tmp_path, fz, warned) -> None:
    scenario = load_csv(write(tmp_path, [HEADER, *constant_rows(f=(0.0, 0.0, fz))]))
    expected = [f"median |f| = {fz:.3g} m/s², expected ≈ 9.81 (specific force includes gravity)"] if warned else []
    assert scenario.info["warnings"] == expected


@pytest.mark.parametrize(("fz", "refused"), [(0.49, False), (0.5, True), (1.0, True), (1.5, True), (1.51, False)])
def test_a_force_of_about_one_is_read_as_g_only_between_0_5_and_1_5(tmp_path, fz, refused) -> None:
    path = write(tmp_path, [HEADER, *constant_rows(f=(0.0, 0.0, fz))])
    if refused:
        assert refusal(path) == (f"run.csv: columns fx, fy, fz: median |f| = {fz:.3g} — looks like g; multiply by "
                                 "9.81 or label the header fx[g],fy[g],fz[g]")
    else:
        assert load_csv(path).info["warnings"] == [f"median |f| = {fz:.3g} m/s², expected ≈ 9.81 (specific force "
                                                   "includes gravity)"]


def test_one_labelled_force_column_is_enough_to_skip_the_g_check(tmp_path) -> None:
    header = "t,fx,fy,fz[m/s2],wx,wy,wz"
    scenario = load_csv(write(tmp_path, [header, *constant_rows(f=(0.0, 0.0, 1.0))]))
    assert scenario.specific_force[0].tolist() == [0.0, 0.0, 1.0]
    assert scenario.info["units"] == {"t": "SI", "fx": "SI", "fy": "SI", "fz": "m/s2", "wx": "SI", "wy": "SI",
                                      "wz": "SI"}


@pytest.mark.parametrize(("rate", "refused"), [(3.0, False), (3.01, True)])
def test_a_rate_above_3_rad_s_at_the_99th_percentile_is_read_as_deg_s(tmp_path, rate, refused) -> None:
    path = write(tmp_path, [HEADER, *constant_rows(w=(0.0, -rate, 0.0))])
    if refused:
        assert refusal(path) == (f"run.csv: columns wx, wy, wz: 99th percentile |ω| = {rate:.3g} rad/s is implausible "
                                 "for a train — looks like deg/s; multiply by π/180 or label the header wx[deg/s]")
    else:
        assert load_csv(path).angular_rate[0, 1] == -rate
    labelled = write(tmp_path, ["t,fx,fy,fz,wx,wy[rad/s],wz", *constant_rows(w=(0.0, -rate, 0.0))], "lab.csv")
    assert load_csv(labelled).angular_rate[0, 1] == -rate  # one labelled rate column: no guess


def test_the_99th_percentile_not_the_peak_decides_the_deg_s_guess(tmp_path) -> None:
    """100 rows: one spike of 50 rad/s is the 100th percentile; numpy's linear 99th percentile is 0.01·50 + 0.99·1."""
    rows = constant_rows(100, w=(1.0, 0.0, 0.0))
    cells = rows[40].split(",")
    cells[4] = "50.0"
    rows[40] = ",".join(cells)
    assert load_csv(write(tmp_path, [HEADER, *rows])).angular_rate[40, 0] == 50.0  # p99 = 1.49 rad/s
    rows = constant_rows(100, w=(1.0, 0.0, 0.0))
    for k in (10, 20):  # two spikes: the 99th percentile is 50 rad/s
        cells = rows[k].split(",")
        cells[4] = "50.0"
        rows[k] = ",".join(cells)
    assert "99th percentile |ω| = 50 rad/s" in refusal(write(tmp_path, [HEADER, *rows], "two.csv"))


@pytest.mark.parametrize(("dt", "header", "refused"), [(0.5, HEADER, True), (0.49, HEADER, False),
                                                       (0.5, "t[s],fx,fy,fz,wx,wy,wz", False)])
def test_a_median_period_of_half_a_second_or_more_is_refused_unless_the_unit_is_stated(tmp_path, dt, header,
                                                                                        refused) -> None:
    path = write(tmp_path, [header, *constant_rows(dt=dt)])
    if refused:
        assert refusal(path) == ("run.csv: column 't': median sample period 0.5 s is implausible for an IMU record "
                                 "— if the time is in milliseconds, divide by 1000 or label the header t[ms]")
    else:
        assert load_csv(path).dt == pytest.approx(dt, rel=1e-12)


@pytest.mark.parametrize(("n", "refused"), [(9, True), (10, False)])
def test_ten_data_rows_are_the_fewest_accepted(tmp_path, n, refused) -> None:
    path = write(tmp_path, [HEADER, *constant_rows(n)])
    if refused:
        assert refusal(path) == "run.csv: 9 data rows, at least 10 are needed; add samples"
    else:
        assert load_csv(path).n == 10


# --------------------------------------------------------------------------------------- CSV: time base


def jittered(n: int, shift: float, at: int = 20) -> list[str]:
    """Rows on 0.01 s with row ``at`` moved by ``shift`` s; fx = 2t + 1 (interpolates exactly), fz = g."""
    out = []
    for k in range(n):
        t = k * 0.01 + (shift if k == at else 0.0)
        out.append(",".join(repr(x) for x in (t, 2.0 * t + 1.0, 0.0, GRAVITY, 0.0, 0.0, 0.0)))
    return out


@pytest.mark.parametrize(("shift", "refused"), [(0.99e-4, False), (1.01e-4, True)])
def test_sampling_is_uniform_up_to_one_percent_of_the_median_step(tmp_path, shift, refused) -> None:
    path = write(tmp_path, [HEADER, *jittered(40, shift, at=39)])  # only the last step deviates
    if refused:
        message = refusal(path)
        assert message.startswith("run.csv: line 41, column 't': sampling is not uniform (step 0.010101 s, median "
                                  "0.01 s)"), message
    else:
        assert load_csv(path).info["warnings"] == []


def test_a_resampled_file_is_interpolated_onto_its_median_step_and_says_where_it_deviated(tmp_path) -> None:
    """The last row (file line 41) 4 ms late: its step deviates by 40 %; the grid keeps 0.01 s over the span
    0.394 s (⌊39.4⌋ + 1 = 40 samples), and a linear column is reproduced exactly at the new times."""
    scenario = load_csv(write(tmp_path, [HEADER, *jittered(40, 0.004, at=39)]), resample=True)
    assert scenario.info["warnings"] == ["non-uniform sampling (largest step deviation 40.0% at line 41): linearly "
                                         "interpolated onto a uniform 0.01 s grid (40 samples)"]
    np.testing.assert_allclose(scenario.t, np.arange(40) * 0.01, rtol=0, atol=1e-15)
    np.testing.assert_allclose(scenario.specific_force[:, 0], 2.0 * scenario.t + 1.0, rtol=0, atol=1e-12)
    assert scenario.info["rows"] == 40


def test_a_resampled_grid_above_the_budget_is_refused_before_it_is_built(tmp_path, monkeypatch) -> None:
    path = write(tmp_path, [HEADER, *jittered(40, 0.004, at=39)])
    monkeypatch.setattr(csvio, "MAX_RESAMPLED_SAMPLES", 40)
    assert load_csv(path, resample=True).n == 40  # the budget itself is allowed
    monkeypatch.setattr(csvio, "MAX_RESAMPLED_SAMPLES", 39)
    assert refusal(path, resample=True) == (
        "run.csv: column 't': resampling at the median period 0.01 s would give 40 samples, above the memory budget "
        "of 39; fix the time column (gaps or wrong unit)")


def test_time_stamps_start_at_zero_and_the_origin_is_stated(tmp_path) -> None:
    rows = [",".join(repr(x) for x in (1000.0 + 0.25 * k, 0.0, 0.0, GRAVITY, 0.0, 0.0, 0.0)) for k in range(12)]
    scenario = load_csv(write(tmp_path, ["t[s],fx,fy,fz,wx,wy,wz", *rows]))
    assert scenario.t.tolist() == [0.25 * k for k in range(12)]
    assert scenario.info["time_origin_s"] == 1000.0 and scenario.info["delimiter"] == ","


def test_a_time_that_does_not_increase_is_named_with_both_values(tmp_path) -> None:
    rows = constant_rows(20)
    rows[10], rows[11] = rows[11], rows[10]  # file lines 12 (t = 0.11) and 13 (t = 0.1)
    assert refusal(write(tmp_path, [HEADER, *rows])) == (
        "run.csv: line 13, column 't': time 0.1 does not increase (previous 0.11); sort the rows by time and remove "
        "duplicates")


@pytest.mark.parametrize(("column", "value", "accepted", "shown"), [
    (2, 2000.0, True, ""), (2, -2500.0, False, "'fy' is -2.5e+03 m/s²"),
    (6, 100.0, True, ""), (6, 150.0, False, "'wz' is 150 rad/s")])
def test_values_beyond_any_imu_are_refused_at_their_line_with_the_unit(tmp_path, column, value, accepted,
                                                                        shown) -> None:
    rows = constant_rows(20)
    cells = rows[7].split(",")
    cells[column] = repr(value)
    rows[7] = ",".join(cells)
    header = "t,fx,fy,fz,wx,wy,wz[rad/s]"  # a labelled rate column: the deg/s guess stays out of the way
    path = write(tmp_path, [header, *rows])
    if accepted:
        assert load_csv(path).n == 20
    else:
        assert refusal(path) == (f"run.csv: line 9, column {shown}, beyond any IMU's range (|f| ≤ 2000 m/s², |ω| ≤ "
                                 "100 rad/s); fix or remove the row")


# -------------------------------------------------------------------------------------- CSV: the reader


def test_chunked_parsing_keeps_every_row_its_file_line_and_the_progress_fractions(tmp_path, monkeypatch) -> None:
    """CHUNK_ROWS = 7 on 30 rows: the data equal a one-chunk read; progress after each chunk is the bytes read so
    far over the file size (counted here from the text); a bad cell in the fourth chunk names its own line; a short
    row ending a chunk that is not the last is a field-count error, not a truncation."""
    rows = [",".join(repr(x) for x in (0.01 * k, 0.1 * k, -0.2, GRAVITY, 0.001 * k, 0.0, 0.003)) for k in range(30)]
    path = write(tmp_path, [HEADER, *rows])
    whole = load_csv(path)
    monkeypatch.setattr(csvio, "CHUNK_ROWS", 7)
    seen: list[float] = []
    chunked = load_csv(path, progress=seen.append)
    np.testing.assert_array_equal(chunked.specific_force, whole.specific_force)
    np.testing.assert_array_equal(chunked.angular_rate, whole.angular_rate)
    size = path.stat().st_size
    read = [len(HEADER) + 1 + sum(len(r) + 1 for r in rows[:stop]) for stop in (7, 14, 21, 28, 30)]
    assert seen == [r / size for r in read] + [1.0]
    spoilt = list(rows)
    spoilt[23] = spoilt[23].replace("-0.2", "x", 1)
    assert refusal(write(tmp_path, [HEADER, *spoilt], "bad.csv")) == (
        "bad.csv: line 25, column 'fy': 'x' is not a number; use plain decimal numbers (SI units)")
    short = list(rows)
    short[27] = short[27].rsplit(",", 1)[0]  # the last row of the fourth chunk: 6 fields
    assert refusal(write(tmp_path, [HEADER, *short], "short.csv")) == (
        "short.csv: line 29 has 6 fields, expected 7 (t,fx,fy,fz,wx,wy,wz); fix the delimiter or the row")
    short = list(rows)
    short[29] = short[29].rsplit(",", 1)[0]
    assert "line 31 has 6 of 7 fields — the file looks truncated" in refusal(write(tmp_path, [HEADER, *short],
                                                                                  "cut.csv", end=""))


def test_save_csv_in_chunks_writes_every_row_once_in_repr(tmp_path, monkeypatch) -> None:
    t = np.arange(17) * 0.1
    force = np.column_stack([np.sin(t), np.cos(t), np.full(17, GRAVITY)])
    rate = np.column_stack([t / 3.0, -t, t * t])
    monkeypatch.setattr(csvio, "CHUNK_ROWS", 5)
    save_csv(Scenario("x", t, force, rate), tmp_path / "out.csv")
    expected = [HEADER] + [",".join(repr(float(x)) for x in row) for row in np.column_stack([t, force, rate])]
    assert (tmp_path / "out.csv").read_text(encoding="utf-8") == "\n".join(expected) + "\n"


def test_tab_and_semicolon_files_state_their_delimiter(tmp_path) -> None:
    rows = constant_rows(12, f=(0.5, -0.25, GRAVITY))
    tab = load_csv(write(tmp_path, [HEADER.replace(",", "\t")] + [r.replace(",", "\t") for r in rows], "tab.csv"))
    semicolon = load_csv(write(tmp_path, [HEADER.replace(",", ";")]
                               + [r.replace(",", ";").replace(".", ",") for r in rows], "semi.csv"))
    assert tab.info["delimiter"] == "\t" and semicolon.info["delimiter"] == ";"
    assert tab.specific_force[3].tolist() == semicolon.specific_force[3].tolist() == [0.5, -0.25, GRAVITY]


def test_a_numeric_first_line_with_decimal_commas_is_refused_as_a_missing_header(tmp_path) -> None:
    rows = [r.replace(",", ";").replace(".", ",") for r in constant_rows(12)]
    assert refusal(write(tmp_path, rows)) == ("run.csv: line 1 holds numbers but a header row is expected; add the "
                                              "header line 't,fx,fy,fz,wx,wy,wz' above the data")


def test_unexpected_header_names_are_shortened_and_at_most_three_shown(tmp_path) -> None:
    long = "a" * 30
    header = f"t,fx,fy,fz,wx,wy,wz,{long},b,c,d,b"
    assert refusal(write(tmp_path, [header])) == (
        f"run.csv: line 1, header: unexpected {'a' * 21}…, b, c; duplicated b; the header must name exactly the "
        "columns t,fx,fy,fz,wx,wy,wz")
    assert "line 1, header column 3 '1x' is not a column name" in refusal(write(tmp_path, ["t,fx,1x,fz,wx,wy,wz"]))


def test_a_line_of_exactly_the_longest_length_is_read_and_one_more_character_is_refused(tmp_path) -> None:
    limit = csvio.MAX_CSV_LINE_CHARS
    comment = "#" + "x" * (limit - 2)  # with its newline: exactly the limit
    assert load_csv(write(tmp_path, [comment, HEADER, *constant_rows(12)])).n == 12
    assert refusal(write(tmp_path, [comment + "x", HEADER, *constant_rows(12)])) == (
        f"run.csv: line 1 is longer than {limit} characters (a header or row of seven numbers needs under 200); "
        "this is not a scenario CSV")


def test_nul_bytes_and_non_utf8_bytes_are_placed_in_the_file(tmp_path, monkeypatch) -> None:
    """The byte offset is the file's own (a text-mode read reports it inside its decoder's buffer: it said byte 0
    here), with its line; also past the first 8 KiB, after a byte-order mark, and across the search's chunks."""
    rows = constant_rows(12)
    rows[4] = rows[4] + "\x00"
    assert refusal(write(tmp_path, [HEADER, *rows])) == ("run.csv: line 6 contains NUL bytes; this is not a text CSV "
                                                         "file")
    path = tmp_path / "latin.csv"
    path.write_bytes(HEADER.encode() + b"\n0,\xe9")
    assert refusal(path) == "latin.csv: byte 22 (line 2) is not UTF-8 text; save the file as UTF-8 CSV"
    body = ("\n".join([HEADER, *constant_rows(300)]) + "\n").encode()
    assert len(body) > 8192
    path.write_bytes(b"\xef\xbb\xbf" + body + b"1.0,\xc3\xa9,\xff\n")  # é is UTF-8; 0xff is not
    assert refusal(path) == (f"latin.csv: byte {3 + len(body) + 7} (line 302) is not UTF-8 text; save the file as "
                             "UTF-8 CSV")
    monkeypatch.setattr(utf8, "CHUNK_BYTES", 5)  # the bad byte's sequence split across reads
    assert utf8.first_bad_byte(path) == (3 + len(body) + 7, 302)
    path.write_bytes(body + b"\xc3")  # a sequence cut by the end of the file
    assert utf8.first_bad_byte(path) == (len(body), 302)
    path.write_bytes(body)
    assert utf8.first_bad_byte(path) is None


@pytest.mark.parametrize(("cell", "parsed"), [("FX[g]", ("fx", "g")), (" wx ( deg/s ) ", ("wx", "deg/s")),
                                              ("t", ("t", None)), ("1x", None), ("fx[g", None)])
def test_header_cells_give_the_lower_case_name_and_the_unit(cell, parsed) -> None:
    assert header_cell(cell) == parsed


# ------------------------------------------------------------------------------------------- runs


def test_the_digest_is_sha256_of_time_force_and_rate_as_little_endian_doubles_past_one_block() -> None:
    scenario = make_scenario("tilt-step", sample_rate=2000.0, duration=40.0)  # 80 001 samples: two blocks
    assert scenario.n > 65_536
    expected = hashlib.sha256()
    for array in (scenario.t, scenario.specific_force, scenario.angular_rate):
        expected.update(np.asarray(array, dtype="<f8").tobytes())
    assert scenario.digest() == expected.hexdigest()


def test_a_run_evaluated_in_small_blocks_equals_the_run_in_one_block(monkeypatch) -> None:
    whole = make_scenario("braking", sample_rate=200.0, duration=12.0)
    monkeypatch.setattr(scenarios, "BLOCK_SAMPLES", 333)
    blocks = make_scenario("braking", sample_rate=200.0, duration=12.0)
    for name in ("specific_force", "angular_rate", "attitude", "speed"):  # the vibration sums restart per block:
        np.testing.assert_allclose(getattr(blocks, name), getattr(whole, name), rtol=0, atol=1e-12, err_msg=name)
    assert whole.info["sample_rate_hz"] == 200.0


def test_runs_from_the_first_threaded_size_up_to_the_second_are_built_on_two_threads_with_the_same_values(
        monkeypatch) -> None:
    """THREADED_SAMPLES = (lo, hi): a run of lo ≤ n < hi samples is built on a pool of two threads, a shorter or a
    longer one (the hour at 1 kHz: the threads' malloc arenas) on this thread; the values equal the one-thread run.
    The bounds are shrunk here to (1 000, 3 000) so that 200-Hz runs of 4 s (801), 12 s (2 401) and 20 s (4 001)
    fall below, inside and above them."""
    import concurrent.futures

    pools = []
    real_pool = concurrent.futures.ThreadPoolExecutor

    def spy(*args, **kwargs):
        pools.append(kwargs.get("max_workers", args[0] if args else None))
        return real_pool(*args, **kwargs)

    monkeypatch.setattr(concurrent.futures, "ThreadPoolExecutor", spy)
    one_thread = {}
    for duration in (4.0, 12.0, 20.0):
        monkeypatch.setattr(scenarios, "THREADED_SAMPLES", (0, 0))
        one_thread[duration] = make_scenario("braking", sample_rate=200.0, duration=duration)
    assert pools == []
    monkeypatch.setattr(scenarios, "THREADED_SAMPLES", (1_000, 3_000))
    for duration, expected in ((4.0, []), (12.0, [2]), (20.0, [])):
        pools.clear()
        run = make_scenario("braking", sample_rate=200.0, duration=duration)
        assert (run.n, pools) == (int(200 * duration) + 1, expected), duration
        for name in ("specific_force", "angular_rate", "attitude", "speed"):
            np.testing.assert_array_equal(getattr(run, name), getattr(one_thread[duration], name), err_msg=name)


def test_time_base_properties_of_a_run_that_does_not_start_at_zero() -> None:
    t = 5.0 + np.arange(11) * 0.125
    scenario = Scenario("late", t, np.zeros((11, 3)), np.zeros((11, 3)))
    assert (scenario.n, scenario.dt, scenario.duration, scenario.sample_rate) == (11, 0.125, 1.25, 8.0)
    with pytest.raises(ValueError):
        scenario.t[0] = 0.0  # read-only views


def test_the_sample_grid_counts_a_duration_that_rounds_just_below_a_whole_sample() -> None:
    assert 0.29 * 100.0 < 29.0  # 28.999999999999996
    grid = scenarios._sample_grid(0.29, 100.0)
    assert grid.size == 30 and grid[-1] == pytest.approx(0.29)


def test_equilibrium_cant_and_the_curve_info_by_en_13803s_rule() -> None:
    """h_eq = 11.8·V²/R mm (V km/h), the deficiency h_eq − h, the cant rate h·v/L_clothoid and asin(h/1.5 m)."""
    assert scenarios._equilibrium_cant(160 * KMH, -1200.0) * 1000 == pytest.approx(11.8 * 160**2 / 1200, abs=0.1)
    elements = [scenarios.Straight(50.0), scenarios.Curve(600.0, 330.0, 90.0, 0.150),
                scenarios.Curve(-900.0, 400.0, 80.0, 0.100)]
    left, right = scenarios._curve_info(elements, 100 * KMH)
    assert left == {"radius_m": 600.0, "direction": "left", "arc_m": 330.0, "clothoid_m": 90.0, "cant_mm": 150.0,
                    "cant_angle_rad": pytest.approx(0.10017, abs=1e-5),
                    "cant_deficiency_mm_at_design_speed": pytest.approx(11.8 * 100**2 / 600 - 150, abs=0.15),
                    "cant_rate_mm_s_at_design_speed": pytest.approx(150 * 100 / 3.6 / 90, abs=0.05)}
    assert right["direction"] == "right" and right["cant_angle_rad"] == pytest.approx(math.asin(0.1 / 1.5), abs=1e-5)
    assert right["cant_deficiency_mm_at_design_speed"] == pytest.approx(11.8 * 100**2 / 900 - 100, abs=0.15)
    assert right["cant_rate_mm_s_at_design_speed"] == pytest.approx(100 * 100 / 3.6 / 80, abs=0.05)


@pytest.fixture(scope="module")
def service_hour_inputs() -> dict:
    """The service-hour run's elements, track, adhesion and plan, captured where the speed simulation starts."""
    captured: dict = {}

    class Captured(Exception):
        pass

    def capture(track, adhesion, traction, plan, duration, *args):
        captured.update(track=track, adhesion=adhesion, traction=traction, plan=plan, duration=duration)
        raise Captured

    original = scenarios._simulate_speed
    scenarios._simulate_speed = capture
    try:
        with pytest.raises(Captured):
            make_scenario("service-hour", sample_rate=500.0, seed=2)
    finally:
        scenarios._simulate_speed = original
    return captured


def test_service_hour_curves_have_the_stated_cant_and_clothoid(service_hour_inputs) -> None:
    """Cant = equilibrium cant at 160 km/h − 80 mm clipped to 20–150 mm; clothoid = the length that keeps the cant
    rate at 45 mm/s at 160 km/h, at least 60 m (the track's curvature knots give each element's length)."""
    track = service_hour_inputs["track"]
    knots, curvature = track.curvature.knots, track.curvature.values
    cant = track.cant.values
    v = 160 * KMH
    arcs = np.flatnonzero((curvature[1:] != 0) & (curvature[1:] == curvature[:-1]))  # arc ends: κ equal at both
    assert arcs.size > 10
    for end in arcs + 1:
        radius = 1.0 / curvature[end]
        assert abs(radius) in (1200.0, 2000.0, 3000.0, 4500.0)
        h_eq = 11.8 * 160**2 / abs(radius) / 1000.0
        expected_cant = min(0.15, max(0.02, h_eq - 0.08))
        assert abs(cant[end]) == pytest.approx(expected_cant, abs=2e-4)
        assert np.sign(cant[end]) == np.sign(radius)
        clothoid = knots[end - 1] - knots[end - 2]
        assert clothoid == pytest.approx(max(60.0, abs(cant[end]) * 1000.0 * v / 45.0), rel=1e-9)
        assert knots[end + 1] - knots[end] == pytest.approx(clothoid, rel=1e-9)


def test_service_hour_plan_is_a_dwell_then_whole_cycles_until_the_hour_is_planned(service_hour_inputs) -> None:
    """10 s dwell, then (accelerate, cruise 60–300 s, brake 0.7 m/s², dwell 20–40 s) cycles; each cycle counts
    cruise + dwell + 2·v/0.5 s, and cycles are added until that sum reaches the run's length (and no further)."""
    plan, duration = service_hour_inputs["plan"], service_hour_inputs["duration"]
    assert duration == 3600.0 and plan[0].kind == "dwell" and plan[0].duration == 10.0
    cycles = [plan[i:i + 4] for i in range(1, len(plan), 4)]
    planned = [10.0]
    for accelerate, cruise, brake, dwell in cycles:
        assert (accelerate.kind, cruise.kind, brake.kind, dwell.kind) == ("accelerate", "cruise", "brake", "dwell")
        assert accelerate.speed == cruise.speed and cruise.speed in (120 * KMH, 160 * KMH)
        assert 60.0 <= cruise.duration <= 300.0 and 20.0 <= dwell.duration <= 40.0 and brake.deceleration == 0.7
        planned.append(planned[-1] + cruise.duration + dwell.duration + 2 * cruise.speed / 0.5)
    assert planned[-2] < duration <= planned[-1]
    traction = service_hour_inputs["traction"]
    assert (traction.max_acceleration, traction.power_to_mass) == (0.6, scenarios.TRACTION_POWER_TO_MASS)


def test_service_hour_adhesion_patches_fall_and_recover_over_20_m(service_hour_inputs) -> None:
    mu = service_hour_inputs["adhesion"].mu
    knots, values = mu.knots, mu.values
    assert knots[0] == 0.0 and values[0] == 0.12
    for k in range(1, len(knots), 4):
        start, low_start, low_end, end = knots[k:k + 4]
        assert (low_start - start, end - low_end) == pytest.approx((20.0, 20.0))
        assert 200.0 <= low_end - low_start <= 600.0
        assert values[k] == values[k + 3] == 0.12 and values[k + 1] == values[k + 2]
        assert 0.05 <= values[k + 1] <= 0.08
        if k + 4 < len(knots):
            assert 3000.0 <= knots[k + 4] - end + 40.0 <= 8000.0  # the next patch 3–8 km after this one's length


def test_chirp_lines_are_whole_period_disjoint_and_stop_at_0_4_of_the_sample_rate() -> None:
    for rate, top in ((20.0, 8.0), (200.0, 20.0)):
        lines = scenarios.chirp_lines(60.0, rate)
        union = np.sort(np.concatenate(lines))
        assert np.unique(union).size == union.size  # disjoint
        bins = union * 60.0
        np.testing.assert_allclose(bins, np.round(bins), atol=1e-9)  # whole periods in 60 s
        assert union[0] == pytest.approx(3 / 60)  # 0.05 Hz · 60 s = 3 periods
        assert union[-1] == pytest.approx(top) and len(lines) == 5
        for c in range(5):
            np.testing.assert_allclose(lines[c], union[c::5])  # dealt round-robin over the sorted lines


def test_chirp_fades_in_over_a_quarter_of_a_short_run() -> None:
    """A 4 s run: the fade lasts min(2 s, 4/4) = 1 s, so the signal at t = 0.5 s is half the unfaded multisine
    (raised cosine: ½ − ½cos(π/2) = ½) in proportion to its value at mid-run (fade 1)."""
    sc = make_scenario("chirp", sample_rate=100.0, duration=4.0)
    assert sc.info["fade_s"] == 1.0
    assert sc.info["lines_per_channel"] == {name: len(f) for name, f in
                                             zip(("fx", "fy", "wx", "wy", "wz"), scenarios.chirp_lines(4.0, 100.0),
                                                 strict=True)}
    freqs = scenarios.chirp_lines(4.0, 100.0)[0]
    k = np.arange(1, freqs.size + 1)
    phases = -np.pi * k * (k - 1) / freqs.size
    unfaded = np.sum(np.cos(2 * np.pi * freqs[None, :] * sc.t[:, None] + phases[None, :]), axis=1)
    ratio = sc.specific_force[:, 0] / np.where(np.abs(unfaded) > 0.5, unfaded, np.nan)
    middle = np.nanmedian(ratio[(sc.t > 1.0) & (sc.t < 3.0)])
    at_half = np.abs(sc.t - 0.5) < 1e-9
    assert ratio[at_half][0] == pytest.approx(0.5 * middle, rel=1e-9)
    assert sc.specific_force[0, 0] == 0.0 and sc.specific_force[-1, 0] == pytest.approx(0.0, abs=1e-12)


def test_resampling_by_an_odd_ratio_keeps_a_slow_sine_and_removes_one_above_0_45_of_the_new_rate() -> None:
    t = 3.0 + np.arange(2001) / 1000.0  # 2 s from t = 3 s
    slow = 0.2 * np.sin(2 * np.pi * 10.0 * t)
    fast = 0.2 * np.sin(2 * np.pi * 250.0 * t)
    force = np.column_stack([slow, fast, np.full(t.size, GRAVITY)])
    sc = Scenario("sines", t, force, np.zeros((t.size, 3)), info={"from": "test"})
    out = scenarios.resample(sc, 333.3)
    assert out.t[0] == 3.0 and out.n == int(2.0 * 333.3) + 1
    np.testing.assert_allclose(np.diff(out.t), 1 / 333.3, rtol=1e-9)
    inner = (out.t > 3.1) & (out.t < 4.9)
    np.testing.assert_allclose(out.specific_force[inner, 0], 0.2 * np.sin(2 * np.pi * 10.0 * out.t[inner]),
                               atol=2e-3)
    assert np.max(np.abs(out.specific_force[inner, 1])) < 2e-3  # 250 Hz: above the 150 Hz cut-off
    assert out.info["resampled"] == {"from_hz": pytest.approx(1000.0), "to_hz": 333.3,
                                     "method": "Butterworth low-pass + linear interpolation"}
    assert out.info["from"] == "test" and out.info["sample_rate_hz"] == 333.3
    # at 160 Hz, just above the 0.45·333.3 = 150 Hz cut-off: the forward-backward 8th-order digital Butterworth
    # (bilinear, prewarped) passes |H|² = 1/(1 + (tan(π·160/1000)/tan(π·150/1000))¹⁶) of the amplitude, zero phase;
    # then the 1 kHz samples are interpolated linearly
    edge = 0.2 * np.sin(2 * np.pi * 160.0 * t)
    near = scenarios.resample(Scenario("edge", t, np.column_stack([edge, edge, edge]), np.zeros((t.size, 3))), 333.3)
    passed = 1.0 / (1.0 + (math.tan(math.pi * 0.160) / math.tan(math.pi * 0.45 * 0.3333)) ** 16)
    expected = np.interp(near.t, t, passed * edge)
    inner = (near.t > 3.2) & (near.t < 4.8)
    np.testing.assert_allclose(near.specific_force[inner, 0], expected[inner], rtol=0, atol=0.02 * 0.2 * passed)


@pytest.mark.parametrize(("rate", "resampled"), [(199.0, True), (200.0, False)])
def test_physical_runs_below_200_hz_are_made_at_1_khz_and_resampled(rate, resampled) -> None:
    sc = make_scenario("standstill", sample_rate=rate, duration=1.0)
    assert ("resampled" in sc.info) == resampled
    if resampled:
        assert sc.info["resampled"]["from_hz"] == pytest.approx(1000.0)
    assert make_scenario("tilt-step", sample_rate=50.0, duration=1.0).info.get("resampled") is None


def test_a_mounted_run_below_200_hz_is_made_at_1_khz_and_resampled() -> None:
    sc = make_scenario("turnout", sample_rate=100.0, duration=1.0, mounting="bogie")
    assert sc.info["resampled"]["from_hz"] == pytest.approx(1000.0) and sc.n == 101
    assert sc.info["mounting"]["value"] == "bogie"


def test_mounting_refusals_name_the_choices() -> None:
    with pytest.raises(InputError) as caught:
        make_scenario("braking", mounting="bogie")
    assert str(caught.value) == ("scenario 'braking' has no suspension model, so mounting='bogie' does not apply; use "
                                 "one of: emergency-braking, curve-deficiency, turnout, line-run, wsp-braking-leaves, "
                                 "traction-spin-wet, line-adhesion or mounting='carbody'")
    with pytest.raises(InputError) as caught:
        make_scenario("turnout", mounting="roof")
    assert str(caught.value) == "mounting='roof' is not known; choose one of: carbody, bogie, axlebox"


def test_register_scenario_refuses_a_built_in_name_and_passes_the_mounting(monkeypatch) -> None:
    monkeypatch.setattr(scenarios, "_REGISTRY", dict(scenarios._REGISTRY))
    monkeypatch.setattr(scenarios, "_MOUNTED", dict(scenarios._MOUNTED))
    monkeypatch.setattr(scenarios, "_PHYSICAL", set(scenarios._PHYSICAL))
    with pytest.raises(ValueError, match="scenario 'braking' is already a built-in run"):
        scenarios.register_scenario("braking", lambda *a: None, "x")
    calls = []

    def builder(rate, seed, duration, mounting):
        calls.append((rate, seed, duration, mounting))
        t = np.arange(int(duration * rate) + 1) / rate
        return Scenario("probe", t, np.zeros((t.size, 3)), np.zeros((t.size, 3)))

    scenarios.register_scenario("probe", builder, "a probe", physical=False)
    scenarios.register_scenario("probe", builder, "a probe again", physical=False)  # a mounted run may re-register
    assert ("probe", "a probe again") in scenarios.describe_scenarios()
    make_scenario("probe", sample_rate=50.0, seed=4, duration=2.0)
    make_scenario("probe", sample_rate=50.0, seed=5, duration=2.0, mounting="axlebox")
    assert calls == [(50.0, 4, 2.0, "carbody"), (50.0, 5, 2.0, "axlebox")]  # not physical: no 1 kHz detour
    scenarios.register_scenario("probe-physical", builder, "physical")
    make_scenario("probe-physical", sample_rate=50.0, seed=6, duration=2.0)
    assert calls[-1] == (1000.0, 6, 2.0, "carbody")


# ------------------------------------------------------------------------------------------- library


def test_suspension_chains_per_mounting_and_their_refusals() -> None:
    assert library.suspension_chain("axlebox", "roll") == ()
    assert library.suspension_chain("bogie", "pitch") == (library.PRIMARY["pitch"],)
    assert library.suspension_chain("carbody", "yaw") == (library.PRIMARY["yaw"], library.SECONDARY["yaw"])
    with pytest.raises(ValueError, match=r"mounting must be one of .*got 'roof'"):
        library.suspension_chain("roof", "roll")
    with pytest.raises(ValueError, match=r"channel must be one of .*got 'surge'"):
        library.suspension_chain("carbody", "surge")
    x = np.arange(5.0)
    assert library._apply_chain(x, "axlebox", "lateral", 100.0) is x


@pytest.mark.parametrize("channel", ["lateral", "vertical", "roll", "pitch", "yaw"])
def test_transmissibility_is_the_product_of_its_stages_with_unit_gain_at_rest(channel) -> None:
    """T(jω) = Π (2ζω_n·jω + ω_n²)/(−ω² + 2ζω_n·jω + ω_n²), written out per stage; T(0) = 1."""
    num, den = library.transmissibility("carbody", channel)
    for f in (0.0, 0.5, 1.0, 7.0, 30.0):
        s = 2j * np.pi * f
        expected = 1.0
        for mode in (library.PRIMARY[channel], library.SECONDARY[channel]):
            wn, zeta = 2 * np.pi * mode.frequency_hz, mode.damping
            expected *= (2 * zeta * wn * s + wn**2) / (s * s + 2 * zeta * wn * s + wn**2)
        assert np.polyval(num, s) / np.polyval(den, s) == pytest.approx(expected, rel=1e-12)


def test_a_frog_dip_and_its_time_derivatives_match_finite_differences() -> None:
    dip = library.FrogDip(at=10.0)
    h = 1e-5
    t = np.arange(0.0, 0.2, h)
    s = 9.95 + 12.0 * t + 3.0 * t**2  # passes the 0.6 m dip with v = 12 + 6t, a = 6
    z, dz, ddz = dip.evaluate(s, 12.0 + 6.0 * t, np.full(t.size, 6.0))
    inside = (s > 10.0) & (s < 10.6)
    np.testing.assert_allclose(z[inside], -0.5e-3 * (1 - np.cos(2 * np.pi * (s[inside] - 10.0) / 0.6)), rtol=1e-12)
    assert np.all(z[~inside] == 0.0) and z.min() == pytest.approx(-1e-3, abs=1e-9)
    inner = inside[1:-1] & inside[:-2] & inside[2:]
    np.testing.assert_allclose(dz[1:-1][inner], ((z[2:] - z[:-2]) / (2 * h))[inner], rtol=0, atol=1e-6)
    np.testing.assert_allclose(ddz[1:-1][inner], ((z[2:] - 2 * z[1:-1] + z[:-2]) / h**2)[inner], rtol=0, atol=2e-3)


def test_the_library_runs_stated_values_by_hand() -> None:
    """EN 13803's 11.8·V²/R mm, v²/R, atan(1/12) and the emergency stop's times from its schedule."""
    curve = library.curve_values()
    v = 160 / 3.6
    assert curve["equilibrium_cant_mm"] == pytest.approx(11.8 * 160**2 / 1200, abs=0.2)
    assert curve["cant_angle_rad"] == pytest.approx(math.asin(0.102 / 1.5))
    assert curve["cant_rate_mm_s"] == pytest.approx(102 * v / 130)
    assert curve["cant_deficiency_rate_mm_s"] == pytest.approx(curve["cant_deficiency_mm"] * v / 130)
    assert (curve["heading_change_rad"], curve["arc_start_m"], curve["arc_end_m"]) == pytest.approx(
        (730 / 1200, 430.0, 1030.0))
    turnout = library.turnout_values()
    length = 500 * math.atan(1 / 12)
    assert turnout["curve_length_m"] == pytest.approx(41.57, abs=0.01)
    assert turnout["lateral_acceleration_m_s2"] == pytest.approx((60 / 3.6) ** 2 / 500)
    assert turnout["cant_deficiency_mm"] == pytest.approx(11.8 * 60**2 / 500, abs=0.1)
    assert (turnout["first_toe_m"], turnout["second_toe_m"], turnout["end_m"]) == pytest.approx(
        (100.0, 115.0 + length, 115.0 + 2 * length))
    assert turnout["frogs_m"] == pytest.approx([137.0, 152.0 + length])
    stop = library.emergency_braking_profile()
    v_end_of_wsp = v - 0.5 * 1.5 * 2.0 - 1.5 * 6.0 - 1.2 * 6.0
    assert (stop["t_brake"], stop["t_full"], stop["t_wsp_start"], stop["t_wsp_end"]) == (5.0, 7.0, 13.0, 19.0)
    assert stop["t_release"] == pytest.approx(19.0 + (v_end_of_wsp - 0.075) / 1.5)
    assert stop["t_stop"] == pytest.approx(stop["t_release"] + 0.1)
    assert stop["braking_distance_m"] == pytest.approx(stop["distance_m"] - 5.0 * v)


def test_line_run_curves_have_the_stated_cant_and_clothoid() -> None:
    """Cant = equilibrium cant at 160 km/h − 90 mm clipped to 20–150 mm; clothoid for 50 mm/s, at least 80 m."""
    track, elements = library._line_track()
    curves = [e for e in elements if isinstance(e, scenarios.Curve)]
    assert [c.radius for c in curves] == [-1500.0, 2500.0, -1800.0, 3000.0]
    for curve in curves:
        cant = min(0.15, max(0.02, 11.8 * 160**2 / abs(curve.radius) / 1000 - 0.09))
        assert curve.cant == pytest.approx(cant, abs=2e-4)
        assert curve.transition_length == pytest.approx(max(80.0, 1000 * curve.cant * 160 / 3.6 / 50), rel=1e-12)
    total = sum(e.length if isinstance(e, scenarios.Straight) else e.arc_length + 2 * e.transition_length
                for e in elements)
    assert track.length == pytest.approx(total)
    assert track.pitch.value(np.array([0.0, 6500.0 + 200.0]))[1] == pytest.approx(-math.atan(0.004))


def test_scenario_contents_are_each_bands_peak_and_rms() -> None:
    """A 1 Hz sine of 0.3 m/s² on f_x sits in the 0.2–2 Hz band (peak 0.3, RMS 0.3/√2); a constant 0.1 rad/s on
    ω_z stays in the low-pass band (peak = RMS = 0.1) and f_z − g is 0; at 10 Hz the top band stops at 4.5 Hz
    but keeps its name, and a 4 Hz sine is found there."""
    rate = 10.0
    t = np.arange(0, 200.0, 1 / rate)
    fade = np.clip(np.minimum(t, t[-1] - t) / 20.0, 0.0, 1.0) ** 2  # no edge transients in the band filters
    force = np.column_stack([0.3 * np.cos(2 * np.pi * 1.0 * t) * fade, 0.2 * np.cos(2 * np.pi * 4.0 * t) * fade,
                             np.full(t.size, GRAVITY)])  # cosines: their peaks fall on the 10 Hz samples
    rate_channels = np.column_stack([np.zeros(t.size), np.zeros(t.size), np.full(t.size, 0.1)])
    contents = library.scenario_contents(Scenario("probe", t, force, rate_channels))
    assert list(contents["fx"]) == ["0-0.2 Hz", "0.2-2 Hz", "2-10 Hz"]
    peak, rms = contents["fx"]["0.2-2 Hz"]
    middle = np.sqrt(np.mean(fade**2))  # the RMS of the faded sine: 0.3/√2 times that
    assert peak == pytest.approx(0.3, rel=0.01) and rms == pytest.approx(0.3 / math.sqrt(2) * middle, rel=0.01)
    assert contents["fx"]["0-0.2 Hz"][0] < 0.01 and contents["fx"]["2-10 Hz"][0] < 0.01
    assert contents["fy"]["2-10 Hz"] == pytest.approx((0.2, 0.2 / math.sqrt(2) * middle), rel=0.01)
    assert contents["wz"]["0-0.2 Hz"] == pytest.approx((0.1, 0.1), rel=1e-3)
    assert contents["fz"]["0-0.2 Hz"] == pytest.approx((0.0, 0.0), abs=1e-9)


# ------------------------------------------------------------------------------------- the speed kernel

def run_kernel(plan: list[tuple[int, float, float, float]], steps: int, start_speed: float = 0.0,
               grade: np.ndarray | None = None, mu_g: float = 100.0, jerk_limit: float = 1e6,
               loss: float = 0.1, amplitude: float = 0.2, blend: float = 0.05, f_mid: float = 2.0,
               wander_period: float = 1e12, wander_phase: float = 0.0) -> np.ndarray:
    """speed_kernel on a 10 ms grid, no running resistance, 24 W/kg and 0.6 m/s² traction; ``mu_g`` is μ·g."""
    from pipeline.scenario.speed_kernel import speed_kernel

    table = np.zeros(100_000) if grade is None else grade
    kinds, speeds, durations, decelerations = (np.array(x) for x in zip(*plan, strict=True))
    return speed_kernel(steps, 0.01, start_speed, table, np.full(table.size, mu_g), table.size - 2,
                        kinds.astype(np.int64), speeds.astype(float), durations.astype(float),
                        decelerations.astype(float), np.zeros(3), jerk_limit, 0.6, 24.0, loss, amplitude, blend,
                        f_mid, wander_period, wander_phase, 0.0)


def test_traction_follows_the_least_of_adhesion_free_effort_power_and_the_approach_then_the_next_phase() -> None:
    """From a 1 s dwell (the speed leaves 0 two samples after t = 1 s: the dwell's last step is at t = 1.0), full
    traction a = min(0.6, P/v, 0.4·(target − v) − grade) + grade on a grade that grows linearly along the track
    (g·sin θ = 0.002·s, read by linear interpolation of the 1 m table), until v ≥ target − 0.02, then braking."""
    from pipeline.scenario.speed_kernel import ACCELERATE, BRAKE, DWELL

    grade = 0.002 * np.arange(100_000.0)
    plan = [(DWELL, 0.0, 1.0, 0.0), (ACCELERATE, 45.0, 0.0, 0.0), (BRAKE, 0.0, 0.0, 0.7)]
    v = run_kernel(plan, 20_000, grade=grade)
    assert np.all(v[:102] == 0.0) and v[102] > 0.0
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 0.01)])  # the kernel's own distance rule
    top = int(np.argmax(v))
    k = np.arange(102, top)
    g_k = 0.002 * s[k]
    expected = np.minimum(np.minimum(0.6, 24.0 / np.maximum(v[k], 1e-3)), 0.4 * (45.0 - v[k]) - g_k) + g_k
    np.testing.assert_allclose((v[k + 1] - v[k]) / 0.01, expected, rtol=0, atol=1e-9)
    assert np.any(24.0 / v[k] < 0.6) and np.any(0.4 * (45.0 - v[k]) - g_k < np.minimum(0.6, 24.0 / v[k]))
    first_at_target = int(np.flatnonzero(v >= 45.0 - 0.02)[0])
    assert top == first_at_target + 1  # the step at the target still accelerates; the next one brakes
    assert v[top + 1] < v[top]


def test_the_brake_eases_off_as_the_root_of_deceleration_times_speed_below_one_deceleration() -> None:
    from pipeline.scenario.speed_kernel import BRAKE

    v = run_kernel([(BRAKE, 0.0, 0.0, 0.9)], 3000, start_speed=3.0)
    moving = np.flatnonzero(v[:-1] > 0)[:-1]  # the last moving step ends at standstill (clipped to 0)
    expected = 0.9 * np.minimum(1.0, np.sqrt(v[moving] / 0.9))
    np.testing.assert_allclose((v[moving] - v[moving + 1]) / 0.01, expected, rtol=0, atol=1e-9)
    assert np.any(v[moving] < 0.5) and v[-1] == 0.0


@pytest.mark.parametrize(("f_mid", "frequency"), [(2.0, 2.0), (3.6, 3.0), (0.3, 1.0)])
def test_wheel_slide_protection_transmits_the_mean_adhesion_with_its_two_harmonics(f_mid, frequency) -> None:
    """Demand 1.2 m/s², μ·g = 0.5: the transmitted deceleration is 0.5·(1 − 0.1) + 0.2·(sin φ + 0.3·sin 2φ),
    φ̇ = 2π·f with f = f_mid clipped to [1, 3] Hz (the wander's period is made endless): a least-squares fit of
    the speed's slope to those two harmonics gives the mean, 0.2 and 0.06."""
    from pipeline.scenario.speed_kernel import BRAKE

    v = run_kernel([(BRAKE, 0.0, 0.0, 1.2)], 1500, start_speed=40.0, mu_g=0.5, f_mid=f_mid)
    a = np.diff(v) / 0.01
    t = np.arange(a.size) * 0.01
    w = 2 * np.pi * frequency
    design = np.column_stack([np.ones_like(t), np.sin(w * t), np.cos(w * t), np.sin(2 * w * t), np.cos(2 * w * t)])
    coef, *_ = np.linalg.lstsq(design, a, rcond=None)
    np.testing.assert_allclose(np.abs(design @ coef - a).max(), 0.0, atol=1e-9)  # nothing else in the slope
    assert coef[0] == pytest.approx(-0.45, abs=1e-9)
    assert math.hypot(coef[1], coef[2]) == pytest.approx(0.2, abs=1e-9)
    assert math.hypot(coef[3], coef[4]) == pytest.approx(0.06, abs=1e-9)


def test_wheel_slide_protection_fades_in_over_its_blend_as_a_smoothstep() -> None:
    """Demand 1.2 m/s² exceeds μ·g = 1.175 by half the 0.05 m/s² blend: weight 3·½² − 2·½³ = ½, so (no
    oscillation) the transmitted deceleration is 1.2 − ½·(1.2 − 0.9·1.175); below μ·g nothing is taken off."""
    from pipeline.scenario.speed_kernel import BRAKE

    v = run_kernel([(BRAKE, 0.0, 0.0, 1.2)], 200, start_speed=40.0, mu_g=1.175, amplitude=0.0)
    np.testing.assert_allclose(np.diff(v) / 0.01, -(1.2 - 0.5 * (1.2 - 0.9 * 1.175)), rtol=0, atol=1e-9)
    v = run_kernel([(BRAKE, 0.0, 0.0, 1.2)], 200, start_speed=40.0, mu_g=1.2, amplitude=0.0)
    np.testing.assert_allclose(np.diff(v) / 0.01, -1.2, rtol=0, atol=1e-9)
    v = run_kernel([(BRAKE, 0.0, 0.0, 1.2)], 200, start_speed=40.0, mu_g=1.0, amplitude=0.0)
    np.testing.assert_allclose(np.diff(v) / 0.01, -0.9, rtol=0, atol=1e-9)  # beyond the blend: the mean alone


@pytest.mark.parametrize(("name", "axis"), [("tilt-step", "x"), ("tilt-step-y", "y")])
def test_tilt_steps_state_their_axis_size_and_time(name, axis) -> None:
    sc = make_scenario(name, sample_rate=10.0, duration=3.0)
    assert sc.description == f"Calibration: f_{axis} step 0 → 0.3 m/s² at t = 2 s, no noise"
    assert (sc.info["axis"], sc.info["step_m_s2"], sc.info["step_time_s"]) == (axis, 0.3, 2.0)
    column = sc.specific_force[:, "xy".index(axis)]
    assert column[sc.t < 1.95].max() == 0.0 and column[sc.t > 1.95].min() == 0.3  # from the sample at 2.0 s
    assert sc.n == 31 and sc.speed is None


def test_standstill_and_chirp_state_what_they_are() -> None:
    still = make_scenario("standstill", sample_rate=200.0, duration=1.0, seed=7)
    assert still.info == {"speed_m_s": 0.0, "track": "level and straight",
                          "vibration": "none (f = (0, 0, g), ω = 0 exactly)", "seed": 7, "sample_rate_hz": 200.0}
    assert np.all(still.speed == 0.0) and np.all(still.attitude == 0.0)
    chirp = make_scenario("chirp", sample_rate=100.0, duration=10.0, seed=3)
    assert chirp.info["band_hz"] == [0.05, 20.0] and chirp.info["seed"] == 3 and chirp.info["fade_s"] == 2.0
    assert chirp.attitude is None and chirp.speed is None


def test_the_emergency_stops_motion_is_consistent_by_finite_differences() -> None:
    """v, a and jerk of the emergency stop's closed form against central differences of s and v (away from the
    schedule's knots, where a or its slope steps), s = ∫v, and rest from the stop on."""
    motion, profile = library._emergency_motion()
    h = 1e-3
    t = np.arange(0.0, 45.0, h)
    s, v, a, jerk = motion(t)
    knots = np.array([profile[k] for k in ("t_brake", "t_full", "t_wsp_start", "t_wsp_end", "t_release",
                                           "t_stop")])
    away = np.min(np.abs(t[1:-1, None] - knots[None, :]), axis=1) > 5 * h
    np.testing.assert_allclose(((v[2:] - v[:-2]) / (2 * h))[away], a[1:-1][away], rtol=0, atol=3e-5)  # h²/6·v‴
    np.testing.assert_allclose(((a[2:] - a[:-2]) / (2 * h))[away], jerk[1:-1][away], rtol=0, atol=1e-3)
    np.testing.assert_allclose(s[-1], np.sum(0.5 * (v[1:] + v[:-1])) * h, rtol=1e-12)
    stopped = t >= profile["t_stop"]
    assert np.all(v[stopped] == 0.0) and np.all(a[stopped] == 0.0) and np.all(jerk[stopped] == 0.0)
    wsp = (t > profile["t_wsp_start"]) & (t < profile["t_wsp_end"])
    assert np.ptp(a[wsp]) == pytest.approx(2 * 0.4, abs=1e-3)  # ±0.4 m/s² about the 1.2 m/s² mean
    assert np.mean(a[wsp]) == pytest.approx(-1.2, abs=1e-3)


def test_make_scenarios_defaults_are_500_hz_seed_0_the_runs_own_length_and_the_carbody() -> None:
    """The defaults of the signature (the CLI and the GUI pass their own): 500 Hz, seed 0, the run's own 30 s."""
    sc = make_scenario("standstill")
    assert sc.sample_rate == pytest.approx(500.0) and sc.n == 30 * 500 + 1
    assert sc.info["seed"] == 0 and sc.info["sample_rate_hz"] == 500.0
    assert make_scenario("turnout", duration=0.5).info["mounting"]["value"] == "carbody"


@pytest.mark.parametrize(("name", "stated"), [
    ("braking", {(0.0, 290.0): 0.15, (310.0, 600.0): 0.055, (620.0, 5000.0): 0.10}),
    ("traction", {(0.0, 450.0): 0.05, (470.0, 2400.0): 0.12, (2420.0, 2900.0): 0.07, (2920.0, 30000.0): 0.12}),
])
def test_the_adhesion_a_run_simulates_is_the_one_its_info_states(monkeypatch, name, stated) -> None:
    """μ(s) handed to the speed simulation, on each stretch the run's info names (dry section, low-adhesion
    patch, …), equals the stated value there."""
    captured = {}
    original = scenarios._simulate_speed

    def spy(track, adhesion, *args, **kwargs):
        captured["mu"] = adhesion.mu
        return original(track, adhesion, *args, **kwargs)

    monkeypatch.setattr(scenarios, "_simulate_speed", spy)
    sc = make_scenario(name, sample_rate=200.0, duration=1.0)
    values = sc.info["adhesion_mu"]["value"]
    assert sorted(values.values()) == sorted(set(stated.values()))
    for (start, end), mu in stated.items():
        s = np.linspace(start, end, 50)
        np.testing.assert_array_equal(captured["mu"].value(s), mu, err_msg=f"{name} {start}–{end} m")
        assert mu in values.values()


CARBODY_MODES_HZ, BOGIE_CONTENT_HZ = (0.5, 2.0), (3.0, 9.0)
"""The vibration's stated source (``VIBRATION_SPEC["source"]``): carbody modes 0.5–2 Hz, bogie content 3–9 Hz."""


def test_every_temporal_vibration_mode_lies_in_the_band_its_source_states_and_is_drawn_inside_it() -> None:
    """Each temporal mode's frequency band lies inside the carbody (0.5–2 Hz) or the bogie (3–9 Hz) range the
    table's source states, the larger-amplitude mode of a channel is the carbody's, and ``Vibration.railway``
    draws every mode's frequency inside its band and its amplitude at 0.6–1.0 of the stated one (40 seeds)."""
    spec = scenarios.VIBRATION_SPEC
    assert "carbody modes 0.5–2 Hz" in spec["source"] and "bogie content 3–9 Hz" in spec["source"]
    for channel, modes in spec["temporal"].items():
        for f_low, f_high, _ in modes:
            assert f_low < f_high, channel
            assert any(low <= f_low and f_high <= high for low, high in (CARBODY_MODES_HZ, BOGIE_CONTENT_HZ)), \
                f"{channel}: {f_low}–{f_high} Hz is in neither stated range"
        carbody = [m for m in modes if m[1] <= CARBODY_MODES_HZ[1]]
        assert carbody and max(m[2] for m in carbody) == max(m[2] for m in modes), channel
    for seed in range(40):
        vibration = scenarios.Vibration.railway(np.random.default_rng(seed))
        for channel, modes in spec["temporal"].items():
            drawn = vibration.temporal[channel]
            assert drawn.shape == (len(modes), 3)
            for (amplitude, omega, phase), (f_low, f_high, stated) in zip(drawn, modes, strict=True):
                assert 2 * math.pi * f_low <= omega <= 2 * math.pi * f_high, (seed, channel)
                assert 0.6 * stated <= amplitude <= stated and 0.0 <= phase <= 2 * math.pi
