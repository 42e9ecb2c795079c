"""Robot programs (pipeline/programs): results that are computed and were never asserted — the numbers inside the
checker's one-line verdicts, the edges of its tolerances, its peaks and margins, the decimation's bookkeeping, the
odometer's fades, the header's fields and the refusals of hand-made program files (issue 22).

Oracles: programs built here in closed form (a constant acceleration a from row r gives the central-difference
speed a·T·(k − r) and acceleration a exactly; a quintic ramp stays inside every limit), message texts written out
by hand from the module docstrings (degrees with the stated decimals), the smoothstep 10τ³ − 15τ⁴ + 6τ⁵ written out
here, trapezoid sums by hand, scipy's rotations for the URDF transforms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.kinematics.limit_policy import limit_policy
from pipeline.kinematics.robots import load_robot
from pipeline.programs.checker import ProgramFile, check_file, check_program, finite_program

T = 0.002  # s, the SMART SiX C4G Open cycle (pipeline/programs/c4g.py)
HOME = np.radians([0.0, 0.0, 0.0, 0.0, 90.0, 0.0])  # SMART SiX calibration pose in the URDF convention


@pytest.fixture(scope="module")
def smart_six():
    return load_robot("smart_six")


def at_home(rows: int = 40, home: np.ndarray = HOME) -> np.ndarray:
    return np.tile(home, (rows, 1))


def constant_acceleration(rows: int, joint: int, start: int, a: float) -> np.ndarray:
    """At home until row ``start``, then joint ``joint`` at q = a·T²·(k − start)²/2 (from rest, accelerating)."""
    q = at_home(rows)
    k = np.arange(rows) - start
    q[:, joint] += np.where(k > 0, 0.5 * a * (k * T) ** 2, 0.0)
    return q


def quintic_ramp(rows: int, joint: int, start: int, stop: int, height: float) -> np.ndarray:
    """At home, then joint ``joint`` raised by ``height`` rad along 10s³ − 15s⁴ + 6s⁵ between rows start and stop."""
    q = at_home(rows)
    s = np.clip((np.arange(rows) - start) / (stop - start), 0.0, 1.0)
    q[:, joint] += height * (10 * s**3 - 15 * s**4 + 6 * s**5)
    return q


# ---------------------------------------------------------------------------------------------- checker verdicts


def test_a_late_row_is_named_with_its_step_and_time_and_the_timing_tolerance_is_one_ppm_plus_a_nanosecond():
    """Row 10 stamped 0.5 ms late: 'row 10 is 2.500 ms after the previous one at t = 0.018 s'. A step off by less
    than 1e-6·T + 1 ns (3 ns at 2 ms) passes, by more is refused."""
    q = at_home()
    t = np.arange(40) * T
    t[10:] += 0.5e-3
    result = check_program(q, T, "smart_six", HOME, t=t)
    assert result.violation == ("timing: row 10 is 2.500 ms after the previous one at t = 0.018 s, not the "
                                "controller period 2 ms")
    for late, passes in ((2.9e-9, True), (3.1e-9, False), (-3.1e-9, False)):
        t = np.arange(40) * T
        t[10:] += late
        assert check_program(q, T, "smart_six", HOME, t=t).passed is passes, late


def test_a_start_away_from_home_is_named_in_degrees_and_the_position_tolerance_is_the_quantum_plus_1e_12():
    q = at_home()
    q[:, 2] += 0.01  # 0.573°
    assert check_program(q, T, "smart_six", HOME).violation == (
        "start: joint_3 starts at 0.573°, not at home 0.000° (URDF convention); the program must start at home")
    for offset, passes in ((1e-4 + 0.5e-12, True), (1e-4 + 3e-12, False)):
        q = at_home()
        q[:, 2] += offset
        assert check_program(q, T, "smart_six", HOME, quantum=1e-4).passed is passes, offset


def test_a_position_past_either_limit_is_named_with_that_limit_and_its_source(smart_six):
    source = limit_policy(smart_six, False).limit("position", 0).source
    above = HOME.copy()
    above[0] = smart_six.q_max[0] + math.radians(0.1)
    assert check_program(at_home(home=above), T, smart_six, above).violation == (
        f"position: joint_1 at 170.100° passes its limit 170.000° at t = 0.000 s (URDF convention; {source})")
    below = HOME.copy()
    below[1] = smart_six.q_min[1] - math.radians(0.05)
    assert check_program(at_home(home=below), T, smart_six, below).violation == (
        f"position: joint_2 at -85.050° passes its limit -85.000° at t = 0.000 s (URDF convention; {source})")
    # later in the run: the row where it passes, at its time; within the quantum it passes
    edge = HOME.copy()
    edge[0] = smart_six.q_max[0]
    q = at_home(home=edge)
    q[10:, 0] += 2e-8
    assert check_program(q, T, smart_six, edge).violation.startswith("position: joint_1 at 170.000° passes its "
                                                                     "limit 170.000° at t = 0.020 s")
    q = at_home(home=edge) + [1e-6 - 1e-9, 0, 0, 0, 0, 0]
    assert check_program(q, T, smart_six, q[0], quantum=1e-6).passed
    q = at_home(home=edge) + [1e-6 + 5e-12, 0, 0, 0, 0, 0]
    assert check_program(q, T, smart_six, q[0], quantum=1e-6).violation.startswith("position: joint_1")


def test_a_jump_is_named_with_its_size_the_cycle_and_what_the_speed_limit_allows(smart_six):
    """A step of joint 2 just above v_max·T + 2δ (and a change of speed as large) is a jump at the row it leaves;
    just below it, the same step is refused for its acceleration (joint 2's estimate is hard), not as a jump."""
    allowance = smart_six.v_max[1] * T
    for factor, kind in ((1.0 + 1e-6, "continuity"), (1.0 - 1e-6, "acceleration")):
        q = at_home()
        q[20:, 1] += factor * allowance
        result = check_program(q, T, smart_six, HOME)
        assert result.violation.startswith(f"{kind}: joint_2"), result.violation
        assert "at t = 0.038 s" in result.violation
    q = at_home()
    q[20:, 1] += math.radians(3.0)
    assert check_program(q, T, smart_six, HOME).violation == (
        "continuity: joint_2 jumps 3.000° in one 2 ms cycle at t = 0.038 s (its speed limit allows 0.320°)")
    # with a stated resolution δ the allowance is v_max·T + 2δ
    q = at_home()
    q[20:, 1] += allowance + 1.5e-6
    assert check_program(q, T, smart_six, HOME).violation.startswith("continuity")
    assert not check_program(q, T, smart_six, HOME, quantum=1e-6).violation.startswith("continuity")


def test_speed_over_its_limit_is_named_at_the_first_row_over_it_with_the_peaks_in_closed_form(smart_six):
    """Joint 6 accelerates from rest at a = 10 rad/s² (half its estimate) from row 20: the central-difference
    speed at row 20 + m is a·T·m = 0.02·m rad/s, first above the 9.5993 rad/s (550°/s) limit at m = 480
    (9.6 rad/s = 550.04°/s); the peak speed is that of the last inner row, the peak acceleration a exactly
    (a/2 at row 20), the closest approach to a limit that of the last row."""
    rows, start, a, j = 520, 20, 10.0, 5
    q = constant_acceleration(rows, j, start, a)
    result = check_program(q, T, smart_six, HOME)
    source = limit_policy(smart_six, False).limit("velocity", j).source
    assert result.violation == (f"speed: joint_6 moves at 550.04°/s at t = {(start + 480) * T:.3f} s, over its "
                                f"limit 550.00°/s ({source})")
    peak = a * T * (rows - 2 - start)
    assert result.peak_speed[j] == pytest.approx(peak, rel=1e-9)
    assert result.speed_ratio[j] == pytest.approx(peak / smart_six.v_max[j], rel=1e-9)
    assert result.peak_acceleration[j] == pytest.approx(a, rel=1e-6)
    assert result.acceleration_ratio[j] == pytest.approx(a / smart_six.a_max[j], rel=1e-6)
    assert result.peak_speed[:5] == (0.0,) * 5 and result.peak_acceleration[:5] == (0.0,) * 5
    top = 0.5 * a * ((rows - 1 - start) * T) ** 2
    assert result.min_position_margin[j] == pytest.approx(smart_six.q_max[j] - top, rel=1e-12)
    expected_margin = np.minimum(HOME - smart_six.q_min, smart_six.q_max - HOME)
    np.testing.assert_allclose(result.min_position_margin[:5], expected_margin[:5], rtol=1e-12)
    assert result.duration == pytest.approx((rows - 1) * T, abs=1e-15)


def test_the_speed_tolerance_is_the_quantum_per_period_plus_1e_9_of_the_limit(smart_six):
    """Joint 6 accelerates from rest so that only its last inner row reaches the speed v (a·T·500 = v): v = v_max·
    (1 + 0.5e-9) passes the speed check (the refusal is then the end away from home), v_max·(1 + 2e-9) is refused
    for its speed; a stated quantum δ allows δ/T more."""
    j, v_max, rows, start = 5, smart_six.v_max[5], 522, 20
    for speed, quantum, passes in ((v_max * (1 + 0.5e-9), 0.0, True), (v_max * (1 + 2e-9), 0.0, False),
                                   (v_max + 0.9e-6 / T, 1e-6, True), (v_max + 1.1e-6 / T, 1e-6, False)):
        q = constant_acceleration(rows, j, start, speed / (T * (rows - 2 - start)))
        result = check_program(q, T, smart_six, HOME, quantum=quantum)
        assert result.peak_speed[j] == pytest.approx(speed, rel=1e-12)
        assert result.violation.startswith("end" if passes else "speed"), (speed, quantum, result.violation)


def test_an_acceleration_over_a_hard_estimate_is_refused_with_why_and_over_a_soft_one_only_warned(smart_six):
    """Joint 1 (nothing published guards it: its estimate refuses) at 1.5·a_max from row 20: refused at row 21
    (row 20 sees a/2) with 558.6°/s² against 372.4°/s²; joint 4 (payload moments published) at 1.5·a_max only
    warned: its peak, the row where it peaks, the percentage of the estimate."""
    policy = limit_policy(smart_six, False)
    a = 1.5 * smart_six.a_max[0]  # 9.75 rad/s²
    result = check_program(constant_acceleration(40, 0, 20, a), T, smart_six, HOME)
    limit = policy.limit("acceleration", 0)
    assert result.violation == (f"acceleration: joint_1 accelerates at 558.6°/s² at t = 0.042 s, over its limit "
                                f"372.4°/s² ({limit.source}; {limit.reason})")
    # joint 4: a deceleration growing by 1.25 rad/s² a row from row 20, so that its peak (row 38, −22.5 rad/s²,
    # 150 % of the 15 rad/s² estimate) is one row, of the magnitude
    q = at_home(40)
    for k in range(1, 39):
        q[k + 1, 3] = 2 * q[k, 3] - q[k - 1, 3] - 1.25 * max(0, k - 20) * T**2
    result = check_program(q, T, smart_six, HOME)
    assert not result.violation.startswith("acceleration")  # it ends away from home: that is the refusal
    limit = policy.limit("acceleration", 3)
    assert result.warnings == (f"acceleration: joint_4 peaks at 1289.2°/s² at t = 0.076 s, 150 % of its estimated "
                               f"limit 859.4°/s² ({limit.source}): a warning, not a refusal; {limit.reason}",)


def test_an_end_away_from_home_and_an_end_in_motion_are_named_with_the_end_time(smart_six):
    q = quintic_ramp(150, 2, 10, 110, 0.01)  # joint 3 up 0.573° and held: inside every limit
    assert check_program(q, T, smart_six, HOME).violation == (
        "end: joint_3 ends at 0.573°, not at home 0.000° at t = 0.298 s (URDF convention); the program must end "
        "at home")
    q = at_home()
    q[-1, 4] += 0.5 * smart_six.a_max[4] * T**2  # 4e-5 rad in the last step: at rest still, not at home
    result = check_program(q, T, smart_six, HOME)
    assert result.violation == ("end: joint_5 ends at 90.002°, not at home 90.000° at t = 0.078 s (URDF "
                                "convention); the program must end at home")
    q = at_home()
    q[-2, 4] += 1.5 * smart_six.a_max[4] * T**2  # one row out and back: ends at home, but moving
    assert check_program(q, T, smart_six, HOME).violation == (
        "end: joint_5 is still moving at the last row (t = 0.078 s); the program must end at rest")


def test_a_start_in_motion_states_the_first_steps_speed(smart_six):
    q = at_home()
    q[1:, 3] += 1.5 * smart_six.a_max[3] * T**2  # 9e-5 rad in one step: 2.58°/s
    assert check_program(q, T, smart_six, HOME, t=None).violation == (
        "start: joint_4 is already moving at t = 0 s (2.58°/s); the program must start at rest")


def test_at_the_same_time_timing_comes_before_the_start_before_a_position_limit_before_a_jump(smart_six):
    away = HOME.copy()
    away[0] = smart_six.q_max[0] + 0.01  # past the limit, and not the home stated
    q = at_home(home=away)
    t = np.arange(40) * T
    t[1:] += 1e-4
    assert check_program(q, T, smart_six, HOME, t=t).violation.startswith("timing: row 1 ")
    assert check_program(q, T, smart_six, HOME).violation.startswith("start: joint_1 starts at")
    assert check_program(q, T, smart_six, away).violation.startswith("position: joint_1")
    # at the limit, 1 nrad past it at row 10 and a 3° jump from there: both at t = 0.020 s, the position first
    edge = HOME.copy()
    edge[0] = smart_six.q_max[0]
    q = at_home(home=edge)
    q[10, 0] += 1e-9
    q[11:, 0] -= math.radians(3.0)
    assert check_program(q, T, smart_six, edge).violation.startswith("position: joint_1 at 170.000° passes its "
                                                                     "limit 170.000° at t = 0.020 s")


# ---------------------------------------------------------------------------------------------- checked files


@pytest.mark.parametrize(("change", "message"), [
    ({"period": float("nan")}, "c4g program: period nan s is not a controller period (0.1 ms … 1 s)"),
    ({"period": 0.9e-4}, "c4g program: period 9e-05 s is not a controller period (0.1 ms … 1 s)"),
    ({"period": 1.1}, "c4g program: period 1.1 s is not a controller period (0.1 ms … 1 s)"),
    ({"q": np.zeros((1, 6))}, "c4g program: expected at least two rows of 6 joint values, got shape (1, 6)"),
    ({"q": np.zeros((5, 5))}, "c4g program: expected at least two rows of 6 joint values, got shape (5, 5)"),
    ({"q": "nan at 3, 4"}, "c4g program: point 4, joint 5: nan is not a finite angle"),
    ({"home": np.zeros(5)}, "c4g program: the stated home [0.0, 0.0, 0.0, 0.0, 0.0] is not six finite angles"),
    ({"home": [0, 0, np.inf, 0, 0, 0]}, "c4g program: the stated home [0.0, 0.0, inf, 0.0, 0.0, 0.0] is not six "
                                        "finite angles"),
    ({"t": "nan at 7"}, "c4g program: point 8: the time stamps are not one finite value per point"),
    ({"t": np.arange(9) * T}, "c4g program: point 0: the time stamps are not one finite value per point"),
    ({"quantum": 0.01}, "c4g program: the stated resolution 0.01 rad is not a resolution"),
    ({"quantum": -1e-9}, "c4g program: the stated resolution -1e-09 rad is not a resolution"),
])
def test_a_program_file_with_a_broken_field_is_refused_naming_it(change, message):
    q, t = at_home(10), np.arange(10) * T
    fields = {"period": T, "q": q, "home": HOME, "quantum": 0.0, "t": t}
    fields.update(change)
    if isinstance(fields["q"], str):
        fields["q"] = q.copy()
        fields["q"][3, 4] = np.nan
    if isinstance(fields["t"], str):
        fields["t"] = t.copy()
        fields["t"][7] = np.nan
    program = ProgramFile("c4g", "smart_six", fields["period"], fields["q"], np.asarray(fields["home"], float),
                          quantum=fields["quantum"], t=fields["t"])
    with pytest.raises(InputError) as info:
        check_file(program)
    assert str(info.value) == message


def test_program_file_edges_of_period_and_resolution_are_accepted():
    for period in (1e-4, 1.0):
        assert finite_program(ProgramFile("c4g", "smart_six", period, at_home(3), HOME)).period == period
    assert check_file(ProgramFile("c4g", "smart_six", T, at_home(10), HOME, quantum=0.0099)).passed


# ---------------------------------------------------------------------------------------------- decimation


def test_the_period_factor_is_a_whole_multiple_within_one_ppb_or_refused_naming_both_periods():
    from pipeline.programs.decimate import coarsest_factor, period_factor

    assert period_factor(0.002, 0.008, "ur") == 4
    assert period_factor(0.008, 0.008, "ur") == 1
    assert period_factor(0.002 * (1 + 0.5e-9), 0.008, "ur") == 4  # 4e-12 s off: within 1e-9 of 8 ms
    for period in (0.002 * (1 + 2e-9), 0.003, 0.01, 0.02):  # 1.6e-11 s off; not a divisor; coarser (factor 1, 0)
        with pytest.raises(InputError) as info:
            period_factor(period, 0.008, "--format ur (ur10)")
        assert str(info.value) == (f"--format ur (ur10): the controller takes 8 ms cycles, the run's controller "
                                   f"period {period * 1e3:g} ms does not divide it; rerun with clik.period = 0.008 "
                                   "or a divisor of it (e.g. 0.002)")
    assert coarsest_factor(0.002, 0.01) == 5
    assert coarsest_factor(0.002, 0.006) == 3  # 0.006 / 0.002 = 2.9999999999999996 in floating point
    assert coarsest_factor(0.002, 0.0099) == 4
    assert coarsest_factor(0.002, 0.001) == 1  # never below one


def _cubic_program(rows: int, replay_start: int):
    """A bare program: joint 2 follows q = 40·t³ (s) throughout, the replay from ``replay_start`` to 10 rows before
    the end, approach before it and retreat after."""
    from pipeline.programs.program import Program, ProgramPhase

    t = np.arange(rows) * T
    q = np.zeros((rows, 6))
    q[:, 1] = 40.0 * t**3
    phases = (ProgramPhase("approach", 0, replay_start), ProgramPhase("replay", replay_start, rows - 10),
              ProgramPhase("retreat", rows - 10, rows))
    return Program(robot="ur10", joint_names=tuple(f"j{i}" for i in range(1, 7)), period=T, q=q, home=q[0],
                   phases=phases, source="q", fade=0.0, replay_offset=replay_start * T, run_name="cubic",
                   predicted=q + 1.0, predicted_source="hand", replay_start_speed=0.0, replay_end_speed=0.0)


@pytest.mark.parametrize(("rows", "replay_start"), [(101, 12), (103, 13), (100, 16)])
def test_decimated_rows_phases_and_deviation_against_the_rows_picked_by_hand(rows, replay_start):
    """k = 4: ``before`` = (−replay_start) mod 4 rows of home ahead so that the replay's first row is kept, rows
    of the last pose behind so that the last one is; every kept row j is the full row 4j − before (clipped to the
    ends), in the phase that holds that row; the deviation is the largest |full − np.interp of the kept rows|
    (a cubic: largest in the last interval), named with its joint and time; the stated figures and line agree."""
    from pipeline.programs.decimate import decimate_program

    full = _cubic_program(rows, replay_start)
    k = 4
    result = decimate_program(full, k)
    program = result.program
    before = (-replay_start) % k
    source = np.arange(program.n) * k - before
    np.testing.assert_array_equal(program.q, full.q[np.clip(source, 0, rows - 1)])
    np.testing.assert_array_equal(program.predicted, full.predicted[np.clip(source, 0, rows - 1)])
    assert (program.n - 1) * k - before >= rows - 1 > (program.n - 2) * k - before  # ends on the last full row
    assert program.period == pytest.approx(k * T, rel=1e-15)
    for phase in full.phases:
        held = np.flatnonzero((np.clip(source, 0, rows - 1) >= phase.start) & (np.clip(source, 0, rows - 1)
                                                                              < phase.stop))
        assert (program.phase(phase.name).start, program.phase(phase.name).stop) == (held[0], held[-1] + 1)
    replay_row = program.phase("replay").start
    assert source[replay_row] == replay_start
    assert program.replay_offset == pytest.approx(replay_row * k * T, rel=1e-15)
    # the deviation, by np.interp between the kept rows at their full-row positions
    padded_t = (np.arange(-before, (program.n - 1) * k - before + 1)) * T
    padded = full.q[np.clip(np.arange(-before, (program.n - 1) * k - before + 1), 0, rows - 1), 1]
    miss = np.abs(np.interp(padded_t, source * T, program.q[:, 1]) - padded)
    at = int(np.argmax(miss))
    assert result.max_deviation == pytest.approx(miss[at], rel=1e-9)
    assert result.deviation_joint == "j2"
    assert result.deviation_time == pytest.approx(at * T, abs=1e-12)  # program time of the decimated program
    assert result.to_dict() == {"from_period_s": T, "period_s": program.period, "factor": 4, "rows": program.n,
                                "max_deviation_deg": pytest.approx(math.degrees(miss[at]), rel=1e-9),
                                "max_deviation_joint": "j2", "max_deviation_at_s": pytest.approx(at * T, abs=1e-12)}
    assert result.line() == (f"decimated 2 ms → 8 ms (one cycle in 4 kept, {program.n} rows); straight lines "
                             f"between the kept rows leave the full program by up to {math.degrees(miss[at]):.4f}° "
                             f"(j2 at t = {at * T:.3f} s)")


def test_a_factor_of_one_is_the_program_itself_and_a_factor_below_one_or_a_single_row_is_refused():
    import dataclasses

    from pipeline.programs.decimate import decimate_program

    full = _cubic_program(41, 8)
    same = decimate_program(full, 1)
    assert same.program is full and same.factor == 1 and same.source_period == T
    assert (same.max_deviation, same.deviation_joint, same.deviation_time) == (0.0, "j1", 0.0)
    with pytest.raises(ValueError, match=r"^factor must be ≥ 1, got 0$"):
        decimate_program(full, 0)
    single = dataclasses.replace(full, q=full.q[:1], predicted=full.predicted[:1],
                                 phases=(full.phases[0].__class__("replay", 0, 1),))
    with pytest.raises(InputError) as info:
        decimate_program(single, 4)
    assert str(info.value) == "program: 1 rows are too few to keep every 4th; lengthen the dwell"


# ---------------------------------------------------------------------------------------------- odometer


def _smoothstep(tau):
    tau = np.clip(tau, 0.0, 1.0)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


@pytest.fixture(scope="module")
def odometer_program():
    """A 1 s SMART SiX replay whose train speed rises 20 → 21 m/s, built into a program (fade 0.3 s, dwell 0.2 s)."""
    import dataclasses

    from pipeline.programs.program import ProgramParams, build_program
    from pipeline.programs.rundir import RunData

    robot = load_robot("smart_six")
    t = np.arange(501) * T
    q = robot.neutral_q + 0.04 * np.sin(2 * np.pi * 0.5 * t[:, None] + np.array([0.3, 1.1, 2.0, 0.7, 1.5, 0.2]))
    run = RunData(robot="smart_six", t=t, period=T, command=q, source="q", speed=20.0 + t, name="ramp")
    program = build_program(run, ProgramParams(fade=0.3, dwell=0.2), predict=False)
    wheels = dataclasses.replace(run, wheel_speed=np.column_stack([(20.0 + t) / r for r in (0.45, 0.44, 0.43, 0.42)])
                                 * 1.01, wheel_radii=(0.45, 0.44, 0.43, 0.42))
    return run, wheels, program


def test_wheel_speed_is_the_train_speed_over_the_radius_faded_like_the_motion_and_integrated_by_trapezoids(
        odometer_program):
    from pipeline.programs.odometer import OdometerParams, odometer_signals

    run, _, program = odometer_program
    signals = odometer_signals(program, run, OdometerParams(wheel_radius=0.5, axles=("a", "b")))
    expected = np.zeros(program.n)
    replay, head, tail = program.phase("replay"), program.phase("fade-in"), program.phase("fade-out")
    assert head.stop - head.start == 150 == tail.stop - tail.start
    expected[replay.start : replay.stop] = 20.0 + run.t
    expected[head.start : head.stop] = 20.0 * _smoothstep(np.arange(150) / 150)
    expected[tail.start : tail.stop] = 21.0 * _smoothstep(1.0 - np.arange(1, 151) / 150)
    np.testing.assert_allclose(signals.train_speed, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(signals.t, np.arange(program.n) * T)
    assert signals.axles == ("a", "b") and signals.wheel_speed.shape == (program.n, 2)
    np.testing.assert_allclose(signals.wheel_speed, np.column_stack([expected / 0.5] * 2), rtol=1e-12, atol=1e-12)
    angle = [0.0]
    for k in range(1, program.n):
        angle.append(angle[-1] + 0.5 * (expected[k] + expected[k - 1]) / 0.5 * T)
    np.testing.assert_allclose(signals.wheel_angle[:, 1], angle, rtol=1e-10, atol=1e-12)
    assert not signals.slip.any() and signals.slip.shape == (program.n, 2)
    assert signals.radius_summary == 0.5 == signals.wheel_radius and signals.wheel_radii is None
    assert signals.slip_source.startswith("zero: the run carries no per-axle wheel streams")


def test_per_axle_wheel_streams_give_four_axles_with_their_own_radii_and_slip(odometer_program):
    from pipeline.programs.odometer import OdometerParams, odometer_signals

    _, wheels, program = odometer_program
    signals = odometer_signals(program, wheels)
    assert signals.axles == ("axle_1", "axle_2", "axle_3", "axle_4")
    assert signals.radius_summary == [0.45, 0.44, 0.43, 0.42] and signals.wheel_radius == 0.45
    replay = program.phase("replay")
    speed = 20.0 + wheels.t
    np.testing.assert_allclose(signals.wheel_speed[replay.start : replay.stop, 2], 1.01 * speed / 0.43, rtol=1e-12)
    np.testing.assert_allclose(signals.slip[replay.start : replay.stop], 0.01 * np.column_stack([speed] * 4),
                               rtol=1e-9)
    assert signals.slip_source.startswith("per-axle wheel streams of the run (odometry.csv)")
    # other axles asked for: the streams are not used
    chosen = odometer_signals(program, wheels, OdometerParams(axles=("axle_9",)))
    assert chosen.axles == ("axle_9",) and chosen.wheel_radii is None and not chosen.slip.any()


def test_odometer_refusals_name_what_is_missing(odometer_program):
    import dataclasses

    from pipeline.errors import ParameterError
    from pipeline.paramtypes import validate
    from pipeline.programs.odometer import OdometerParams, odometer_signals

    run, _, program = odometer_program
    with pytest.raises(InputError) as info:
        odometer_signals(program, dataclasses.replace(run, speed=None))
    assert str(info.value) == ("odometer: the run's scenario has no speed profile (a CSV recording); odometer "
                               "signals need a built-in scenario")
    shorter = dataclasses.replace(run, t=run.t[:-1], command=run.command[:-1], speed=run.speed[:-1])
    with pytest.raises(InputError, match=r"^odometer: the program was not built from this run \(replay length "
                       r"differs\)$"):
        odometer_signals(program, shorter)
    assert validate(OdometerParams, {"wheel_radius": 1.0}).wheel_radius == 1.0
    for radius in (0.1, 1.01):
        with pytest.raises(ParameterError, match="wheel_radius"):
            validate(OdometerParams, {"wheel_radius": radius})
    assert OdometerParams().wheel_radius == 0.46  # half the 920 mm UIC wheel


# ---------------------------------------------------------------------------------------------- program header

SMART_SIX_SIGN = [-1.0, 1.0, -1.0, -1.0, 1.0, -1.0]  # DESIGN.md: controller = diag(−1, 1, −1, −1, 1, −1)·q + offset
SMART_SIX_OFFSET_DEG = [0.0, 0.0, -90.0, 0.0, 0.0, 0.0]


def test_program_metadata_states_the_program_in_the_controller_convention_by_hand(odometer_program):
    import io
    import json

    from pipeline import __version__
    from pipeline.kinematics.conventions import joint_convention
    from pipeline.programs.header import program_metadata, write_header

    _, _, program = odometer_program
    fields = program_metadata(program, "c4g", joint_convention("smart_six"), 9, "deg")
    sign, offset = np.array(SMART_SIX_SIGN), np.array(SMART_SIX_OFFSET_DEG)
    assert fields["format"] == "c4g" and fields["software"] == f"washout-workbench {__version__}"
    assert fields["robot"] == "smart_six" and fields["joints"] == [f"joint_{j}" for j in range(1, 7)]
    assert fields["sign"] == SMART_SIX_SIGN and fields["offset_deg"] == pytest.approx(SMART_SIX_OFFSET_DEG)
    assert fields["convention"] == "controller = sign * urdf + offset"
    assert (fields["unit"], fields["decimals"], fields["period_s"]) == ("deg", 9, T)
    assert fields["rows"] == program.n and fields["duration_s"] == pytest.approx((program.n - 1) * T, rel=1e-15)
    np.testing.assert_allclose(fields["home_deg"], sign * np.degrees(program.home) + offset, atol=1e-12)
    np.testing.assert_allclose(fields["start_pose_deg"], sign * np.degrees(program.q[0]) + offset, atol=1e-12)
    assert fields["replayed_columns"] == "q_<joint>" and fields["run"] == "ramp"
    assert fields["fade_s"] == pytest.approx(0.3) and fields["replay_offset_s"] == program.phase("replay").start * T
    assert fields["phases"] == {p.name: [p.start, p.stop] for p in program.phases}
    assert list(fields["phases"]) == ["approach", "dwell", "fade-in", "replay", "fade-out", "dwell-end", "retreat"]
    assert fields["payload"]["mass_kg"] == program.payload.mass and len(fields["payload"]["inertia_kg_m2"]) == 6
    handle = io.StringIO()
    assert write_header(handle, "a title", {"a": 1, "b": [1.5, "x"]}) == 3
    assert handle.getvalue() == '# a title\n# a: 1\n# b: [1.5, "x"]\n'
    assert json.loads(handle.getvalue().splitlines()[2].partition(": ")[2]) == [1.5, "x"]


HEADER = ("# hand-written program\n# format: \"c4g\"\n# robot: \"smart_six\"\n# period_s: 0.002\n"
          "# sign: [-1, 1, -1, -1, 1, -1]\n# offset_deg: [0, 0, -90, 0, 0, 0]\n# home_deg: [0, 0, -90, 0, 90, 0]\n"
          "# decimals: 3\n")


def _rows(count: int, columns: int, separator: str) -> list[str]:
    return [separator.join(["0.000", "0.000", "-90.000", "0.000", "90.000", "0.000", "0.000"][:columns])
            for _ in range(count)]


def test_a_bad_value_in_a_text_program_is_named_by_its_line_in_the_file_and_its_column(tmp_path):
    """The line counted here in the file itself: header lines, then (ur) the column-name line, then rows."""
    from pipeline.programs import c4g, ur

    def refused_at_its_line(path, lines: list[str], marker: str, read, column: str) -> None:
        path.write_text("\n".join(lines) + "\n")
        number = next(i for i, line in enumerate(path.read_text().splitlines()) if marker in line) + 1
        with pytest.raises(InputError) as info:
            read(path)
        assert str(info.value) == (f"{path}: line {number}, column {column!r}: {marker} is not a finite number (or "
                                   "empty); re-export the file")

    lines = HEADER.splitlines() + _rows(6, 6, " ")
    lines[len(HEADER.splitlines()) + 3] = "0.000 0.000 nan 0.000 90.000 0.000"
    refused_at_its_line(tmp_path / "p.c4g", lines, "nan", c4g.read, "axis_3")
    header = HEADER.replace('"c4g"', '"ur"')
    lines = header.splitlines() + ["t,q1,q2,q3,q4,q5,q6"] + [f"{k * T:.3f}," + r for k, r in
                                                              enumerate(_rows(6, 6, ","))]
    lines[-2] = lines[-2].replace(",90.000", ",inf")
    path = tmp_path / "p.csv"
    refused_at_its_line(path, lines, "inf", ur.read, "q5")
    path.write_text(header + "t,q1,q2,q3,q4,q5\n" + "\n".join(_rows(3, 6, ",")) + "\n")
    with pytest.raises(InputError, match=r"p\.csv: expected t and 6 joint columns, got 6 columns$"):
        ur.read(path)


def test_a_text_program_with_one_row_too_many_rows_or_words_for_numbers_is_refused(tmp_path, monkeypatch):
    import pipeline.limits
    from pipeline.programs import c4g

    path = tmp_path / "p.c4g"
    path.write_text(HEADER + "\n".join(_rows(1, 6, " ")) + "\n")
    with pytest.raises(InputError) as info:
        c4g.read(path)
    assert str(info.value) == (f"{path}: 1 program rows after the header; a program needs at least two — re-export "
                               "it")
    path.write_text(HEADER + "\n".join(_rows(4, 6, " ")) + "\n")
    monkeypatch.setattr(pipeline.limits, "MAX_CONTROLLER_STEPS", 3)
    with pytest.raises(InputError) as info:
        c4g.read(path)
    assert str(info.value) == f"{path}: 4 rows, above the budget of 3 controller steps"
    monkeypatch.setattr(pipeline.limits, "MAX_CONTROLLER_STEPS", 4)
    assert c4g.read(path).q.shape == (4, 6)
    path.write_text(HEADER + "0 0 -90 0 90 0\n0 zero -90 0 90 0\n")
    with pytest.raises(InputError, match=r"p\.c4g: rows are not numbers \(.{1,90}\)$"):
        c4g.read(path)


def test_header_reading_stops_at_200_lines_and_names_the_first_byte_that_is_not_utf8(tmp_path):
    from pipeline.programs.header import checked_fields, convention_from_fields, excerpt_line, read_header_lines

    path = tmp_path / "p.c4g"
    path.write_text("# x: 1\n" * 250 + "0 0 0 0 0 0\n")
    assert len(read_header_lines(str(path))) == 200
    path.write_text("# x: 1\n# y: 2\n0 0 0 0 0 0\n")
    assert read_header_lines(str(path)) == ["# x: 1", "# y: 2"]
    path.write_bytes(b"# title\n# robot: \xff\n")
    with pytest.raises(InputError) as info:
        read_header_lines(str(path))
    assert str(info.value) == f"{path}: byte 17 of the header is not UTF-8 text; is this an exported program?"
    with pytest.raises(InputError, match=r"^p: the program's header is not a table of fields; re-export the file$"):
        checked_fields([1, 2], "p")
    with pytest.raises(InputError, match=r"^program header: sign/offset_deg unreadable \("):
        convention_from_fields({"robot": "smart_six", "sign": ["a"] * 6, "offset_deg": [0] * 6})
    assert excerpt_line("") == "''" and excerpt_line("first\nsecond") == "'first'"
    assert excerpt_line("x" * 100) == repr("x" * 80) + "…"


# ---------------------------------------------------------------------------------------------- run folders

JOINTS = [f"joint_{j}" for j in range(1, 7)]


def _run_folder(folder, rows: int = 5, report_changes: dict | None = None, joints_text: str | None = None,
                extra: dict | None = None):
    """report.json and joints.csv written by hand: t at 2 ms, q_<joint> = 0.01·row·(joint number)."""
    import json

    folder.mkdir(parents=True, exist_ok=True)
    report = {"robot": {"name": "smart_six", "joint_names": JOINTS},
              "params": {"clik": {"period": T}, "scenario": {"name": "my-recording"}}}
    report.update(report_changes or {})
    (folder / "report.json").write_text(json.dumps(report))
    if joints_text is None:
        header = "t," + ",".join(f"q_{n}" for n in JOINTS)
        body = [f"{k * T:.3f}," + ",".join(f"{0.01 * k * (j + 1):.6f}" for j in range(6)) for k in range(rows)]
        joints_text = "\n".join([header, *body]) + "\n"
    (folder / "joints.csv").write_text(joints_text)
    for name, text in (extra or {}).items():
        (folder / name).write_text(text)
    return folder


def test_a_run_folder_written_by_hand_is_read_with_its_columns_and_refused_piece_by_piece(tmp_path):
    from pipeline.programs.rundir import load_run, run_header

    run = load_run(_run_folder(tmp_path / "run"))
    assert (run.robot, run.period, run.source, run.name, run.n) == ("smart_six", T, "q", "run", 5)
    np.testing.assert_allclose(run.command, 0.01 * np.outer(np.arange(5), np.arange(1, 7)), atol=1e-12)
    assert run.speed is None and run.wheel_speed is None and run.payload is None and run.strict_limits is False
    assert run.predicted is None and run.reference_imu is None and run.predicted_imu_source == ""
    np.testing.assert_array_equal(run.ideal, run.command)

    def refused(folder, message):
        with pytest.raises(InputError) as info:
            load_run(folder)
        assert str(info.value) == message.format(folder=folder)

    refused(tmp_path / "none", "--run: {folder} is not a folder; give the folder written by `workbench run --out DIR`")
    empty = tmp_path / "empty"
    empty.mkdir()
    refused(empty, "--run: {folder}/report.json not found; give the folder written by `workbench run --out DIR`")
    refused(_run_folder(tmp_path / "a", report_changes={"params": {"clik": {}}}),
            "--run: {folder}/report.json is not a workbench report ('period'); rerun `workbench run`")
    five = {"robot": {"name": "smart_six", "joint_names": JOINTS[:5]}}
    refused(_run_folder(tmp_path / "b", report_changes=five),
            "--run: report.json names 5 joints; a robot program needs 6")
    assert run_header(tmp_path / "b", need_joints=False).joint_names == tuple(JOINTS[:5])
    for period in (0.0, -T, float("nan")):
        folder = _run_folder(tmp_path / f"p{period}", report_changes={
            "params": {"clik": {"period": period}, "scenario": {"name": "x"}}})
        refused(folder, f"--run: report.json params.clik.period {period!r} s must be positive; rerun `workbench run`")
    no_t = "x," + ",".join(f"q_{n}" for n in JOINTS) + "\n" + "0,0,0,0,0,0,0\n" * 3
    refused(_run_folder(tmp_path / "c", joints_text=no_t), "run: joints.csv has no column t; rerun `workbench run`")
    no_q = "t," + ",".join(f"q_{n}" for n in JOINTS[:5]) + ",cmd_joint_6\n" + "0,0,0,0,0,0,0\n" * 3
    refused(_run_folder(tmp_path / "d", joints_text=no_q),
            f"run: joints.csv lacks q_<joint> columns for {', '.join(JOINTS)}; rerun `workbench run`")
    text = (tmp_path / "run" / "joints.csv").read_text().replace("0.040000,", ",", 1)
    refused(_run_folder(tmp_path / "e", joints_text=text),
            "run: joints.csv column q_joint_4 has empty or non-finite values; rerun `workbench run`")
    text = (tmp_path / "run" / "joints.csv").read_text().replace("0.006,", "0.0061,", 1)
    refused(_run_folder(tmp_path / "f", joints_text=text),
            "run: joints.csv t is not uniform at the controller period 0.002 s; rerun `workbench run`")
    text = (tmp_path / "run" / "joints.csv").read_text().replace("0.006,", "0.006000002,", 1)  # within 1 ppm + 1 ns
    assert load_run(_run_folder(tmp_path / "g", joints_text=text)).n == 5


def test_a_run_folder_with_commands_odometry_imu_and_payload_is_read_with_each(tmp_path):
    import json

    from pipeline.programs.rundir import load_run, table_path

    header = "t," + ",".join(f"q_{n}" for n in JOINTS) + "," + ",".join(f"cmd_{n}" for n in JOINTS)
    body = [f"{k * T:.3f}," + ",".join(["0.1"] * 6) + "," + ",".join(["0.2"] * 6) for k in range(4)]
    odometry = "t,speed,omega_1,omega_2\n" + "".join(f"{k * T:.3f},{10 + k},{20 + k},{21 + k}\n" for k in range(4))
    imu = "t," + ",".join(f"ref_{c}" for c in ("fx", "fy", "fz", "wx", "wy", "wz")) + "\n" + "0,0,0,9.8,0,0,0\n" * 3
    folder = _run_folder(tmp_path / "run", joints_text="\n".join([header, *body]) + "\n", report_changes={
        "params": {"clik": {"period": T}, "scenario": {"name": "x"}, "robot": {"strict_limits": True},
                   "rig": {"payload": {"mass": 1.25}}},
        "odometry": {"wheel_diameters_m": [0.9, 0.88]}}, extra={"odometry.csv": odometry, "imu.csv": imu})
    run = load_run(folder, with_speed=True)
    assert run.source == "cmd" and run.strict_limits is True and run.payload.mass == 1.25
    np.testing.assert_array_equal(run.command, np.full((4, 6), 0.2))
    np.testing.assert_array_equal(run.ideal, np.full((4, 6), 0.1))
    np.testing.assert_array_equal(run.speed, [10, 11, 12, 13])
    np.testing.assert_array_equal(run.wheel_speed, [[20, 21], [21, 22], [22, 23], [23, 24]])
    assert run.wheel_radii == (0.45, 0.44)
    assert run.reference_imu is None  # an imu table of another length is left out
    # table_path: the file report.json names when it is here, else the Parquet, else the CSV
    (folder / "other.csv").write_text("t\n")
    assert table_path(folder, "joints", {"files": {"joints": "/elsewhere/other.csv"}}) == folder / "other.csv"
    assert table_path(folder, "joints", {"files": {"joints": "missing.csv"}}) == folder / "joints.csv"
    assert table_path(folder, "joints", {"files": {"joints": "report.json"}}) == folder / "joints.csv"
    (folder / "joints.parquet").write_bytes(b"")
    assert table_path(folder, "joints") == folder / "joints.parquet"
    assert json.loads((folder / "report.json").read_text())["odometry"]["wheel_diameters_m"] == [0.9, 0.88]


# ---------------------------------------------------------------------------------------------- formats, moves


def test_c4g_refuses_another_robot_or_period_naming_them():
    from pipeline.programs import c4g

    c4g.check_run("smart_six", 0.002 + 0.5e-12)
    with pytest.raises(InputError) as info:
        c4g.check_run("ur10", 0.002)
    assert str(info.value) == ("--format c4g: the C4G Open stream is for the Comau SMART SiX, this run is on ur10; "
                               "use --format ur, ros2 or rosbag2")
    with pytest.raises(InputError) as info:
        c4g.check_run("smart_six", 0.004)
    assert str(info.value) == ("--format c4g: C4G Open runs at a 2 ms cycle, the run's controller period is 4 ms; "
                               "rerun with clik.period = 0.002")
    with pytest.raises(InputError, match="period is 2.00001 ms"):
        c4g.check_run("smart_six", 0.00200001)


def _goal(points: list[str]) -> str:
    header = ('# goal\n# format: "ros2"\n# robot: "ur10"\n# period_s: 0.01\n# sign: [1, 1, 1, 1, 1, 1]\n'
              '# offset_deg: [0, 0, 0, 0, 0, 0]\n# home_deg: [0, 0, 0, 0, 0, 0]\n# decimals: 6\n')
    return (header + "trajectory:\n  joint_names: [a, b, c, d, e, f]\n  points:\n" + "".join(points)
            + "goal_time_tolerance: {sec: 0, nanosec: 500000000}\n")


def _point(k: int, position: str = "0.5") -> str:
    return (f"  - {{positions: [{position}, 0, 0, 0, 0, 0], velocities: [0, 0, 0, 0, 0, 0], time_from_start: "
            f"{{sec: {k // 100}, nanosec: {(k % 100) * 10_000_000}}}}}\n")


def test_a_ros2_goal_written_by_hand_is_read_with_its_times_and_refused_where_it_is_broken(tmp_path):
    from pipeline.programs import ros2

    path = tmp_path / "goal.yaml"
    path.write_text(_goal([_point(k) for k in (0, 1, 150)]))
    goal = ros2.read(path)
    np.testing.assert_allclose(goal.t, [0.0, 0.01, 1.5], atol=1e-15)
    assert goal.quantum == pytest.approx(1e-6) and goal.period == 0.01 and goal.robot == "ur10"
    np.testing.assert_array_equal(goal.q[:, 0], [0.5] * 3)

    def refused(text: str | bytes, message: str) -> None:
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text)
        with pytest.raises(InputError) as info:
            ros2.read(path)
        assert str(info.value) == f"{path}: {message}"

    good = _goal([_point(0), _point(1)])
    refused(good.replace("  points:\n", "  pts:\n"),
            "no trajectory.points / goal_time_tolerance; not a FollowJointTrajectory goal")
    refused(good.replace("goal_time_tolerance", "tolerance"),
            "no trajectory.points / goal_time_tolerance; not a FollowJointTrajectory goal")
    refused(_goal([_point(0), _point(1, "half")]), "a trajectory point is not in the layout the workbench writes")
    refused(_goal([_point(0)]), "trajectory points must have 6 positions, 6 velocities and a time each (two at least)")
    refused(_goal([_point(0), _point(1, "0.5, 0.1")]),
            "trajectory points must have 6 positions, 6 velocities and a time each (two at least)")
    text = _goal([_point(0), _point(1), _point(2, "nan")])
    line = next(i for i, row in enumerate(text.splitlines()) if "[nan," in row) + 1
    refused(text, f"line {line}, field 'positions': nan is not a finite number; re-export the goal")
    raw = _goal([_point(k) for k in range(400)]).encode()  # 50 kB: the header reader's buffer ends before the byte
    at = raw.rindex(b"positions")
    refused(raw[:at] + b"\xff" + raw[at + 1:], f"byte {at} is not UTF-8 text; not a FollowJointTrajectory goal")


def test_a_move_from_or_to_a_pose_outside_the_limits_is_refused_naming_the_joint_and_a_null_move_is_one_row():
    from pipeline.errors import RobotError
    from pipeline.programs.moves import rest_to_rest

    robot = load_robot("smart_six")
    outside = HOME.copy()
    outside[1] = math.radians(160.0)  # joint 2: −85° … 155°
    with pytest.raises(RobotError) as info:
        rest_to_rest(robot, HOME, outside, T, 0.5, 0.5, 0.1)
    assert str(info.value) == ("move: the goal pose has joint_2 at 160.00°, outside its limits [-85.0°, 155.0°] "
                               "(URDF convention)")
    with pytest.raises(RobotError, match=r"^move: the start pose has joint_2 at 160\.00°"):
        rest_to_rest(robot, outside, HOME, T, 0.5, 0.5, 0.1)
    same = rest_to_rest(robot, HOME, HOME + 0.5e-12, T, 0.5, 0.5, 0.1)
    assert same.shape == (1, 6)
    np.testing.assert_array_equal(same[0], HOME)


def test_a_home_or_replay_outside_the_limits_is_refused_naming_the_joint(odometer_program):
    import dataclasses

    from pipeline.errors import ParameterError, RobotError
    from pipeline.programs.program import ProgramParams, build_program, resolve_home

    robot = load_robot("smart_six")
    for home in ((0, 0, -90, 0, 90), (0, 0, -90, 0, float("nan"), 0)):
        with pytest.raises(ParameterError) as info:
            resolve_home(robot, home)
        assert str(info.value) == "--home: give six finite joint angles in degrees, e.g. --home 0,0,-90,0,90,0"
    with pytest.raises(ParameterError) as info:
        resolve_home(robot, (0, 0, -90, 0, 140, 0))  # axis 5 at 140° (controller = URDF for axis 5)
    assert str(info.value) == ("--home: joint_5 at 140.00° (URDF) is outside its limits [-130.0°, 130.0°]; choose a "
                               "home inside them")
    np.testing.assert_allclose(resolve_home(robot, (0, 0, -90, 0, 90, 0)), HOME, atol=1e-15)
    run, _, program = odometer_program
    for label, row in (("first", 0), ("last", -1)):
        command = np.array(run.command)
        command[row, 1] = math.radians(156.0)
        with pytest.raises(RobotError) as info:
            build_program(dataclasses.replace(run, command=command), ProgramParams(fade=0.3, dwell=0.2))
        assert str(info.value) == f"run: the replay's {label} sample has joint_2 outside its limits"
    # a replay that ends 0.01° inside joint 2's upper limit moving up at 0.2 rad/s: the fade-out runs on by about
    # v·F/2 = 0.03 rad (1.72°, fades.py's docstring), past the limit
    command = np.array(run.command)
    command[:, 1] = robot.q_max[1] - math.radians(0.01) - 0.2 * (run.t[-1] - run.t)
    with pytest.raises(ParameterError) as info:
        build_program(dataclasses.replace(run, command=command), ProgramParams(fade=0.3, dwell=0.2))
    message = str(info.value)
    assert message.startswith("--fade: the fade-out ends with joint_2 outside its limits (")
    assert message.endswith("° URDF); use a shorter fade")
    assert float(message.split("(")[1].split("°")[0]) == pytest.approx(155.0 - 0.01 + math.degrees(0.03), abs=0.05)
    with pytest.raises(KeyError):
        program.phase("no-such-phase")
    mask = program.phase_mask("dwell", "dwell-end")
    assert mask.sum() == 2 * 100 and mask[program.phase("dwell").start] and not mask[program.phase("replay").start]


def test_urdf_joint_transforms_by_hand_and_a_malformed_origin_is_refused():
    from scipy.spatial.transform import Rotation

    from pipeline.programs.urdftf import moving_transforms, urdf_joints

    text = """<robot name="r">
      <joint name="slide" type="prismatic"><parent link="a"/><child link="b"/>
        <origin xyz="1 2 3" rpy="0 0 1.5707963267948966"/><axis xyz="2 0 0"/></joint>
      <joint name="turn" type="revolute"><parent link="b"/><child link="c"/></joint>
      <transmission name="t"><joint name="slide"/></transmission>
    </robot>"""
    slide, turn = urdf_joints(text)
    assert slide.axis == (1.0, 0.0, 0.0) and turn.axis == (1.0, 0.0, 0.0) and turn.xyz == (0.0, 0.0, 0.0)
    pose = moving_transforms(slide, np.array([0.0, 0.5]))
    np.testing.assert_allclose(pose[:, :3], [[1, 2, 3], [1, 2.5, 3]], atol=1e-12)  # x of the child along parent y
    np.testing.assert_allclose(pose[1, 3:], Rotation.from_euler("z", 90, degrees=True).as_quat(), atol=1e-12)
    spin = moving_transforms(turn, np.array([0.3]))
    np.testing.assert_allclose(spin[0, 3:], Rotation.from_rotvec([0.3, 0, 0]).as_quat(), atol=1e-12)
    with pytest.raises(ValueError, match=r"^URDF: expected three numbers, got '1 2'$"):
        urdf_joints('<robot><joint name="j" type="fixed"><parent link="a"/><child link="b"/>'
                    '<origin xyz="1 2"/></joint></robot>')


# ---------------------------------------------------------------------------------------------- summaries


def test_summary_lines_of_a_summary_written_by_hand():
    """Every line of the terminal summary from a summary dict written here (not one the code built)."""
    from pipeline.programs.export import summary_lines

    joint = {"peak_speed_ratio": 0.4567, "peak_acceleration_ratio": 0.1234}
    summary = {
        "robot": "ur10", "run": "braking", "duration_s": 12.3456, "period_s": 0.008, "controller": "UR CB3",
        "replayed": "q_<joint>: the CLIK solution", "phases_s": {"approach": 1.5, "replay": 10.0},
        "fade_s": 2.0, "replay_start_speed_rad_s": math.radians(1.5), "replay_end_speed_rad_s": math.radians(0.25),
        "home_controller_deg": [0.0, -90.0, 90.5, -90.0, -90.0, 0.0],
        "decimation": {"text": "decimated 2 ms → 8 ms"},
        "servoj": {"lookahead_s": 0.1, "gain": 300.0, "from": "the rig section"},
        "odometer": {"axles": ["axle_1", "axle_2"], "wheel_radius_m": 0.46, "slip": "zero"},
        "check": {"passed": False, "violation": "speed: j1 too fast", "warnings": ["acceleration: j2 high"],
                  "joints": {"j1": joint}},
        "torque": {"payload_mass_kg": 0.4, "limits": "UR: published", "joints": {
            "j1": {"peak_nm": 12.345, "at_s": 3.21, "limit_nm": 330.0, "percent_of_limit": 3.7409,
                   "payload_moment_nm": 0.5, "payload_moment_limit_nm": "not published"},
            "j5": {"peak_nm": 1.0, "at_s": 0.0, "limit_nm": "not published", "percent_of_limit": None,
                   "payload_moment_nm": 0.25, "payload_moment_limit_nm": 11.7}}},
    }
    assert summary_lines(summary) == [
        "ur10 program of run 'braking': 12.346 s at 8 ms (UR CB3)",
        "replays q_<joint>: the CLIK solution",
        "phases: approach 1.500 s, replay 10.000 s",
        "fade-in/out 2 s each (replay starts at up to 1.50°/s, ends at up to 0.25°/s)",
        "home (controller convention): 0.000°, -90.000°, 90.500°, -90.000°, -90.000°, 0.000°",
        "decimated 2 ms → 8 ms",
        "servoJ lookahead 0.1 s, gain 300.0 (the rig section)",
        "odometer: axles axle_1, axle_2, wheel radius 0.46 m; slip zero",
        "check: FAIL: speed: j1 too fast",
        "  warning: acceleration: j2 high",
        "  j1: peak speed 45.7 % of limit, peak acceleration 12.3 %",
        "torque (RNEA, 0.4 kg payload; limits: UR: published):",
        "  j1: peak 12.35 N·m at 3.210 s, 3.7 % of 330 N·m",
        "  j5: peak 1.00 N·m at 0.000 s, limit not published; payload moment 0.25 N·m of the allowable 11.7 N·m",
    ]
    passing = {**summary, "check": {**summary["check"], "passed": True, "warnings": []}}
    for key in ("decimation", "servoj", "odometer"):
        del passing[key]
    lines = summary_lines(passing)
    assert len(lines) == 10 and lines[5] == "check: PASS"


def test_the_summary_of_a_program_states_its_phases_home_and_torque_limits(odometer_program):
    """Phase lengths (stop − start)·T, the home in the Comau convention by hand, SMART SiX joint torque limits not
    published and its wrist's allowable payload moments 11.7/11.7/5.8 N·m (Comau manual, checker docstring)."""
    from pipeline.programs.export import make_program
    from pipeline.programs.program import ProgramParams

    run, _, _ = odometer_program
    program, summary, check = make_program(run, ProgramParams(fade=0.3, dwell=0.2), "c4g")
    assert summary["phases_s"] == {p.name: round((p.stop - p.start) * T, 6) for p in program.phases}
    assert summary["phases_s"]["dwell"] == 0.2 and summary["phases_s"]["replay"] == 1.002
    assert summary["home_controller_deg"] == pytest.approx([0.0, 0.0, -90.0, 0.0, 90.0, 0.0], abs=1e-9)
    assert summary["replayed"] == "q_<joint>: the CLIK solution (the run has no rig command)"
    assert (summary["format"], summary["run"], summary["period_s"]) == ("c4g", "ramp", T)
    assert summary["duration_s"] == pytest.approx((program.n - 1) * T, rel=1e-12)
    assert summary["replay_offset_s"] == program.phase("replay").start * T
    torque = summary["torque"]
    assert torque["limits"] == "joint torque limits not published"
    assert [j["limit_nm"] for j in torque["joints"].values()] == ["not published"] * 6
    assert [j["percent_of_limit"] for j in torque["joints"].values()] == [None] * 6
    assert [j["payload_moment_limit_nm"] for j in torque["joints"].values()] == ["not published"] * 3 + [11.7, 11.7,
                                                                                                      5.8]
    assert [j["peak_nm"] for j in torque["joints"].values()] == list(check.peak_torque)
    assert check.passed and summary["check"]["passed"] is True


# ---------------------------------------------------------------------------------------------- ros2 goal sender


def test_the_goal_sender_refuses_each_broken_goal_in_one_line_and_states_what_it_would_send(tmp_path, capsys):
    from pipeline.programs import ros2_send_goal as sender

    path = tmp_path / "goal.yaml"
    good = [_point(k) for k in (0, 1, 2, 3, 4, 150)]
    path.write_text(_goal(good))
    header, names, points = sender.read_goal(str(path))
    assert header["robot"] == "ur10" and header["decimals"] == 6 and names == ["a", "b", "c", "d", "e", "f"]
    assert [p[2] for p in points] == [0, 10_000_000, 20_000_000, 30_000_000, 40_000_000, 1_500_000_000]
    assert points[0] == ([0.5, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0] * 6, 0)
    # 50 Hz: a point every 20 ms (less 20 µs for the stamps' rounding) and the last one
    assert [p[2] for p in sender.read_goal(str(path), 50.0)[2]] == [0, 20_000_000, 40_000_000, 1_500_000_000]
    assert [p[2] for p in sender.read_goal(str(path), 1.0)[2]] == [0, 1_500_000_000]
    assert sender.message_bytes(points) == 6 * (48 + 48 + 8 + 16)
    assert sender.main([str(path), "--dry-run"]) == 0
    assert capsys.readouterr().out == "6 points over 1.500 s, ~0.00 MB as one message, robot ur10\n"

    def refused(text: str, message: str, rate: float | None = None) -> None:
        path.write_text(text)
        with pytest.raises(sender.GoalError) as info:
            sender.read_goal(str(path), rate)
        assert str(info.value) == message.format(path=path)

    refused(_goal(good).replace('# robot: "ur10"', "# robot: {ur10"), "{path}: header field 'robot' is not readable")
    refused(_goal([_point(0), _point(1, "0.5, 0.1")]), "{path}: a trajectory point is not in the layout the workbench "
                                                       "writes")
    refused(_goal([_point(0), _point(1, "inf")]), "{path}: a trajectory point holds a non-finite value")
    refused(_goal([_point(0)]), "{path}: no joint_names or fewer than two points; is this a workbench ros2 goal?")
    refused(_goal(good).replace("  joint_names: [a, b, c, d, e, f]", "  joint_names: [a, b, c, d, e]"),
            "{path}: no joint_names or fewer than two points; is this a workbench ros2 goal?")
    for rate in (0.0, -5.0, float("nan")):
        refused(_goal(good), f"--rate: {rate} Hz is not a rate", rate)
    assert sender.main([str(tmp_path / "missing.yaml"), "--dry-run"]) == 2
    assert capsys.readouterr().err.startswith("error: [Errno 2] No such file or directory")


def test_what_report_json_and_the_headers_can_refuse_is_refused_before_any_table_is_read(tmp_path, monkeypatch):
    import json

    import pipeline.limits
    from pipeline.programs import c4g, ur
    from pipeline.programs.export import read_program, refuse_before_reading
    from pipeline.programs.rundir import run_header

    folder = _run_folder(tmp_path / "run")
    report = json.loads((folder / "report.json").read_text())
    monkeypatch.setattr(pipeline.limits, "MAX_CONTROLLER_STEPS", 1000)
    for samples, refused in ((1000, False), (1001, True)):
        (folder / "report.json").write_text(json.dumps({**report, "scenario": {"samples": samples}}))
        header = run_header(folder)
        if refused:
            with pytest.raises(InputError) as info:
                refuse_before_reading(header, c4g, False)
            assert str(info.value) == ("--run: 1001 controller steps exceed the budget of 1000 (an hour at 2 ms); "
                                       "export a shorter run")
        else:
            refuse_before_reading(header, c4g, False)
    (folder / "report.json").write_text(json.dumps({**report, "scenario": {"samples": 1000}}))
    header = run_header(folder)
    with pytest.raises(InputError) as info:
        refuse_before_reading(header, ur, False)  # a SMART SiX run as a UR stream
    assert str(info.value) == ("--format ur: the ur_rtde stream is for Universal Robots arms, this run is on "
                               "smart_six; use --format c4g, ros2 or rosbag2")
    with pytest.raises(InputError) as info:
        refuse_before_reading(header, c4g, True)  # 'my-recording' is not a built-in scenario: no speed
    assert str(info.value) == "--odometer: the run's scenario has no speed profile (a CSV recording); leave it out"
    with pytest.raises(InputError) as info:
        read_program(tmp_path / "none.c4g")
    assert str(info.value) == f"{tmp_path / 'none.c4g'}: no such file or folder"
    path = tmp_path / "p.txt"
    path.write_text(HEADER.replace('"c4g"', '"abb"') + "0 0 0 0 0 0\n")
    with pytest.raises(InputError) as info:
        read_program(path)
    assert str(info.value) == f"{path}: header format 'abb' is not one the workbench writes"
    with pytest.raises(InputError) as info:
        read_program(tmp_path)  # a folder: read as a bag
    assert str(info.value) == f"{tmp_path}: not a rosbag2 folder (no metadata.yaml)"


def test_an_unknown_format_is_refused_naming_the_formats():
    from pipeline.programs.export import FORMATS, _format

    assert _format("c4g").FORMAT == "c4g"
    with pytest.raises(InputError) as info:
        _format("abb")
    assert str(info.value) == f"--format: unknown format 'abb'; choose one of {', '.join(FORMATS)}"
    assert list(FORMATS) == ["c4g", "ur", "ros2", "rosbag2"]


# ---------------------------------------------------------------------------------------------- UR stream, params


def test_the_ur_stream_check_holds_its_edges_to_the_stated_tolerances():
    """Limits ± 1 nrad, the speed limit × (1 + 1e-6) + 1 nrad per period, the period ± 1 µs, home ± 1 µrad, and
    ur_rtde's servoJ ranges (lookahead 0.03–0.2 s, gain 100–2000) inclusive: just inside passes, just outside not."""
    from pipeline.programs.ur_replay import check_stream

    header = {"period_s": T, "lookahead_s": 0.03, "gain": 300.0, "q_min_rad": [-1.0] * 6, "q_max_rad": [1.0] * 6,
              "v_max_rad_s": [1.0] * 6, "home_rad": [0.0] * 6}
    times = [0.0, T, 2 * T]

    def rows(second: list[float], first: list[float] | None = None) -> list[list[float]]:
        return [first or [0.0] * 6, second, second]

    assert check_stream(header, times, rows([0.0] * 6)) == []
    near = 1.0 - 0.5 * 1.0 * T  # far from the limits: only the stated edge below counts
    for row, passes in (([-1.0 - 0.5e-9] + [0.0] * 5, True), ([-1.0 - 2e-9] + [0.0] * 5, False),
                        ([0.0] * 5 + [1.0 + 0.5e-9], True), ([0.0] * 5 + [1.0 + 2e-9], False), ([near] * 6, True)):
        start = [v - math.copysign(min(abs(v), 0.9 * T), v) for v in row]  # a step within the speed limit
        problems = check_stream({**header, "home_rad": start}, times, [start, row, row])
        assert (problems == []) is passes, (row, problems)
        if not passes:
            assert problems == ["row 1 (t = 0.002 s): a joint is outside its limits"]
    step = 1.0 * T * (1 + 1e-6) + 1e-9
    for size, passes in ((step - 1e-12, True), (step + 1e-12, False)):
        problems = check_stream(header, times, rows([size] + [0.0] * 5))
        assert (problems == []) is passes, (size, problems)
    assert check_stream(header, [0.0, T + 0.9e-6, 2 * T + 0.9e-6], rows([0.0] * 6)) == []
    assert check_stream(header, [0.0, T + 1.1e-6, 2 * T + 1.1e-6], rows([0.0] * 6)) == [
        "row 1: 0.002001 s after the previous row, not 0.002 s"]
    assert check_stream(header, times, rows([0.0] * 6, [0.9e-6] + [0.0] * 5)) == []
    assert check_stream(header, times, rows([0.0] * 6, [1.1e-6] + [0.0] * 5)) == ["the first row is not the home pose"]
    for lookahead, gain, expected in ((0.2, 2000.0, []), (0.0299, 300.0, ["lookahead 0.0299 s outside ur_rtde's "
                                                                          "range (0.03, 0.2)"]),
                                      (0.201, 99.9, ["lookahead 0.201 s outside ur_rtde's range (0.03, 0.2)",
                                                     "gain 99.9 outside ur_rtde's range (100.0, 2000.0)"]),
                                      (0.1, 2000.5, ["gain 2000.5 outside ur_rtde's range (100.0, 2000.0)"])):
        assert check_stream({**header, "lookahead_s": lookahead, "gain": gain}, times, rows([0.0] * 6)) == expected
    assert check_stream({**header, "period_s": 0.0}, times, rows([0.0] * 6)) == ["header: period_s missing or not "
                                                                                "positive"]
    assert check_stream(header, times[:1], [[0.0] * 6]) == ["the stream has fewer than 2 rows"]


def test_program_parameters_accept_their_stated_edges_and_refuse_beyond_them():
    from pipeline.errors import ParameterError
    from pipeline.paramtypes import validate
    from pipeline.programs.program import ProgramParams

    defaults = ProgramParams()
    assert (defaults.fade, defaults.dwell, defaults.velocity_scale, defaults.acceleration_scale, defaults.jerk_time,
            defaults.payload_mass, defaults.goal_rate, defaults.home_deg) == (2.0, 1.0, 0.5, 0.5, 0.1, None, 100.0,
                                                                              None)
    edges = {"fade": (0.0, 60.0, -1e-9, 60.001), "dwell": (0.0, 60.0, -1e-9, 60.001),
             "velocity_scale": (1e-9, 1.0, 0.0, 1.001), "acceleration_scale": (1e-9, 1.0, 0.0, 1.001),
             "jerk_time": (1e-9, 2.0, 0.0, 2.001), "payload_mass": (0.0, 100.0, -1e-9, 100.001),
             "goal_rate": (1.0, 10_000.0, 0.999, 10_000.5)}
    for name, (low, high, below, above) in edges.items():
        for value in (low, high):
            assert getattr(validate(ProgramParams, {name: value}), name) == value
        for value in (below, above):
            with pytest.raises(ParameterError, match=name):
                validate(ProgramParams, {name: value})
