"""The rig loop (issue 18): measured-log readers, alignment, the learning step's convergence check, the run folder
``workbench iterate`` writes, and — on the digital twin with parameters the loop does not know — convergence."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.rig.learning.align import align
from pipeline.rig.learning.ilc import ConvergenceRefused, Uncertainty, contraction, learn
from pipeline.rig.learning.readers import read_measured
from pipeline.rig.tracking import TrackingModel, simulate_tracking

ROOT = Path(__file__).resolve().parents[1]
UR_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
            "wrist_3_joint")
PERIOD = 0.002


def _motion(n: int = 3000, seed: int = 0) -> np.ndarray:
    """A smooth six-joint motion (rad) around the UR10's neutral pose: sums of a few sines."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * PERIOD
    base = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])
    q = np.tile(base, (n, 1))
    for j in range(6):
        for f in rng.uniform(0.2, 4.0, 3):
            q[:, j] += 0.01 * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    return q


# --------------------------------------------------------------------------------------------------- readers


def test_reads_a_ur_rtde_recording_written_like_ur_rtde(tmp_path: Path) -> None:
    """ur_rtde's startFileRecording: a header of the variables with vectors as <name>_<i>, std::fixed with 6
    decimals, one row per cycle, ``timestamp`` = controller time since start (medra-ai/ur_rtde
    src/rtde_receive_interface.cpp @ af3c4fc9). Written here with the csv module, independently of the reader."""
    q = _motion(800)
    stamps = 1234.5 + PERIOD * np.arange(q.shape[0])
    path = tmp_path / "robot_data.csv"
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["timestamp", *(f"target_q_{j}" for j in range(6)), *(f"actual_q_{j}" for j in range(6)),
                         "robot_mode"])
        for stamp, row in zip(stamps, q, strict=True):
            writer.writerow([f"{stamp:.6f}", *(f"{v + 0.1:.6f}" for v in row), *(f"{v:.6f}" for v in row), "7"])
    log = read_measured(path, UR_NAMES, "ur10")
    assert log.format == "rtde"
    np.testing.assert_allclose(log.t, stamps - stamps[0], atol=2e-6)
    np.testing.assert_allclose(log.q, q, atol=6e-7)  # actual_q, not target_q; 6 decimals


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_reads_joint_states_from_a_rosbag2(tmp_path: Path, storage: str) -> None:
    """A bag written with rosbags' Writer (both storage plugins), joint names in another order than the robot's,
    header stamps from an arbitrary epoch; another topic beside it."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    joint_state, header, stamp_type = (types["sensor_msgs/msg/JointState"], types["std_msgs/msg/Header"],
                                       types["builtin_interfaces/msg/Time"])
    string = types["std_msgs/msg/String"]
    q = _motion(500)
    order = [2, 0, 1, 5, 3, 4]
    epoch = 1_700_000_000 * 10**9
    bag = tmp_path / "bag"
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(bag, version=8, storage_plugin=plugin) as writer:
        states = writer.add_connection("/joint_states", joint_state.__msgtype__, typestore=store)
        other = writer.add_connection("/chatter", string.__msgtype__, typestore=store)
        for k, row in enumerate(q):
            ns = epoch + k * 2_000_000
            message = joint_state(header=header(stamp=stamp_type(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                                  name=[UR_NAMES[i] for i in order], position=row[order], velocity=np.zeros(0),
                                  effort=np.zeros(0))
            writer.write(states, ns + 500_000, store.serialize_cdr(message, joint_state.__msgtype__))
            if k % 100 == 0:
                writer.write(other, ns, store.serialize_cdr(string(data="x"), string.__msgtype__))
    log = read_measured(bag, UR_NAMES, "ur10")
    assert log.format == "rosbag2"
    np.testing.assert_allclose(log.t, PERIOD * np.arange(q.shape[0]), atol=1e-9)
    np.testing.assert_array_equal(log.q, q)


def test_reads_the_record_of_our_ur_replay_script(tmp_path: Path) -> None:
    """The replay script's ``stream`` with stand-in RTDE interfaces: its --record rows are read back as they
    were measured (t from the first sample, URDF radians)."""
    from pipeline.programs import ur_replay

    q = _motion(300)

    class Receive:
        def __init__(self) -> None:
            self.k = -1

        def getTimestamp(self) -> float:  # noqa: N802 - ur_rtde's API
            self.k += 1
            return 77.0 + PERIOD * self.k

        def getActualQ(self) -> list[float]:  # noqa: N802
            return list(q[self.k])

    class Control:
        def __getattr__(self, name: str):  # moveJ, servoJ, initPeriod, waitPeriod, servoStop, stopScript
            return lambda *args: None

    header = {"period_s": PERIOD, "lookahead_s": 0.03, "gain": 300, "sign": [1] * 6, "offset_deg": [0.0] * 6}
    path = tmp_path / "measured_joints.csv"
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["t", *(f"q_{name}" for name in UR_NAMES)])
        ur_replay.stream(Control(), Receive(), header, q.tolist(),
                         record=lambda row: writer.writerow([f"{v:.9f}" for v in row]))
    log = read_measured(path, UR_NAMES, "ur10")
    assert log.format == "csv"
    np.testing.assert_allclose(log.t, PERIOD * np.arange(q.shape[0]), atol=1e-9)
    np.testing.assert_allclose(log.q, q, atol=1e-9)


def test_reads_a_c4g_log_of_set_points_and_measured_axes(tmp_path: Path) -> None:
    """12 columns per 2-ms cycle (set points, then measured), degrees in the C4G convention (axis = sign·q +
    offset with sign −1, 1, −1, −1, 1, −1 and offset 0, 0, −90°, 0, 0, 0: the excitation notes)."""
    names = tuple(f"joint_{j + 1}" for j in range(6))
    q = _motion(400) * 0.5
    sign = np.array([-1, 1, -1, -1, 1, -1.0])
    offset = np.array([0, 0, -90, 0, 0, 0.0])
    axes = sign * np.degrees(q) + offset
    path = tmp_path / "c4g_log.txt"
    with path.open("w") as handle:
        handle.write("# C4G Open log, 2 ms\n")
        for row in axes:
            handle.write(" ".join(f"{v:.6f}" for v in (*(row + 1.0), *row)) + "\n")
    log = read_measured(path, names, "smart_six", "c4g")
    np.testing.assert_allclose(log.t, PERIOD * np.arange(q.shape[0]), atol=1e-12)
    np.testing.assert_allclose(log.q, q, atol=1e-7)


def _csv_log(path: Path, rows: list[str]) -> Path:
    path.write_text("t," + ",".join(f"q_{n}" for n in UR_NAMES) + "\n" + "\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize(
    ("rows", "expected"),
    [
        (["0,1,2,3,4,5,6", "0.002,1,2,nan,4,5,6", "0.004,1,2,3,4,5,6"], "line 3"),
        (["0,1,2,3,4,5,6", "0.002,1,2,3,4,5,6", "0.002,1,2,3,4,5,6"], "increase"),
        (["0,1,2,3,4,5,6", "0.001,1,2,3,4,5,6", "100000,1,2,3,4,5,6"], "budget"),
    ],
)
def test_a_bad_csv_log_is_refused_in_one_line(tmp_path: Path, rows: list[str], expected: str) -> None:
    with pytest.raises(InputError, match=expected) as info:
        read_measured(_csv_log(tmp_path / "log.csv", rows), UR_NAMES, "ur10")
    assert "\n" not in str(info.value) and "log.csv" in str(info.value)


def test_an_overlong_line_before_the_header_is_refused_naming_its_line(tmp_path: Path) -> None:
    """A comment line above the budget (MAX_CSV_LINE_CHARS, 4096 characters) before the header: one line naming
    that line of the file, counted from 1 here (line 3: two short comments, then the long one)."""
    from pipeline.limits import MAX_CSV_LINE_CHARS

    path = tmp_path / "long.csv"
    path.write_text("# recorded on the rig\n#\n#" + "x" * MAX_CSV_LINE_CHARS + "\n"
                    + "t," + ",".join(f"q_{n}" for n in UR_NAMES) + "\n0,1,2,3,4,5,6\n")
    with pytest.raises(InputError, match=rf"^--measured: long\.csv line 3 is longer than {MAX_CSV_LINE_CHARS} "):
        read_measured(path, UR_NAMES, "ur10")


def test_an_rtde_recording_with_a_bad_value_names_line_and_field(tmp_path: Path) -> None:
    path = tmp_path / "rtde.csv"
    lines = ["timestamp," + ",".join(f"actual_q_{j}" for j in range(6))]
    lines += [f"{0.002 * k:.6f}," + ",".join(["0.100000"] * 6) for k in range(5)]
    lines[3] = "0.004000,0.1,0.1,inf,0.1,0.1,0.1"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"rtde\.csv line 4 field actual_q_2"):
        read_measured(path, UR_NAMES, "ur10")


def test_a_bag_without_joint_states_is_refused(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    string = store.types["std_msgs/msg/String"]
    with Writer(tmp_path / "bag", version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        c = writer.add_connection("/chatter", string.__msgtype__, typestore=store)
        writer.write(c, 1, store.serialize_cdr(string(data="x"), string.__msgtype__))
    with pytest.raises(InputError, match="no topic /joint_states"):
        read_measured(tmp_path / "bag", UR_NAMES, "ur10")


# ------------------------------------------------------------------------------------------ alignment, check


def test_alignment_recovers_a_clock_offset_below_one_sample() -> None:
    """A log that starts 1.5 s before the run, on a clock 0.7173 s off, sampled at 1 kHz: the offset is found
    to a tenth of a sample of the run grid."""
    q = _motion(5000, seed=3)
    t = np.arange(q.shape[0]) * PERIOD
    true_offset = 1.5 + 0.7173
    log_t = np.arange(-1.5, t[-1] + 1.0, 0.001) + true_offset
    run_time = log_t - true_offset
    log_q = np.column_stack([np.interp(run_time, t, q[:, j]) for j in range(6)])
    result = align(t, q, log_t, log_q, PERIOD)
    assert result.estimated
    assert abs(result.offset - true_offset) < 0.1 * PERIOD
    np.testing.assert_allclose(result.measured, q, atol=2e-5)


MODEL = TrackingModel(0.006, (12.0,) * 6, (0.7,) * 6)


def test_contraction_is_the_closed_form_of_a_delay_error() -> None:
    """Learning with the exact inverse on a plant whose only uncertainty is ±4 ms of whole-period delay:
    ρ(f) = |1 − e^{∓jωδ}| = 2|sin(π f δ)| wherever Q = 1 and L is exact (f ≤ 2/3 of the Q cutoff)."""
    cutoff = 15.0
    frequency = np.linspace(0.0, 10.0, 201)
    _, rho = contraction(MODEL, MODEL, 1, PERIOD, cutoff, Uncertainty(bandwidth=0.0, delay=0.004),
                         frequency_hz=frequency)
    np.testing.assert_allclose(rho, 2.0 * np.abs(np.sin(np.pi * frequency * 0.004)), atol=1e-9)


def test_a_wrong_learning_model_is_refused_naming_joint_and_frequency() -> None:
    q = _motion(2000)
    command = q.copy()
    measured = simulate_tracking(MODEL, command, PERIOD)
    wrong = TrackingModel(0.300, (12.0,) * 6, (0.7,) * 6)  # 294 ms more delay than the arm has
    with pytest.raises(ConvergenceRefused, match=r"joint 1 \(shoulder_pan_joint\).* at \d+\.\d+ Hz") as info:
        learn(q, command, measured, PERIOD, wrong, MODEL, UR_NAMES)
    assert "\n" not in str(info.value)
    with pytest.raises(ConvergenceRefused, match=r"joint 1 .*≥ 1 at 0\.00 Hz"):  # a gain that overshoots at DC
        learn(q, command, measured, PERIOD, MODEL, MODEL, UR_NAMES, gain=2.5)


def test_the_learning_step_on_the_model_itself_inverts_it() -> None:
    """Plant = model, uncertainty as stated: one step from u = q brings the error down by the factor the check
    predicts (ρ < 1): the update is the model's inverse applied to the error, not a copy of it."""
    q = _motion(4000, seed=5)
    measured = simulate_tracking(MODEL, q, PERIOD)
    update = learn(q, q, measured, PERIOD, MODEL, MODEL, UR_NAMES)
    after = simulate_tracking(MODEL, update.command, PERIOD)
    inner = slice(500, -500)
    before_rms = np.sqrt(np.mean((q - measured)[inner] ** 2))
    after_rms = np.sqrt(np.mean((q - after)[inner] ** 2))
    assert after_rms < 0.02 * before_rms
    assert update.check.cutoff_hz > 8.0
    assert all(value < 1.0 for value in update.check.worst)


def test_the_creep_weight_is_its_closed_form_at_constant_speeds() -> None:
    """w = v²/(v² + v_c²) of the ideal speed: a joint at constant speed v_c has w = 1/2, at 3·v_c 9/10, at rest 0;
    joints without a reversal term keep w = 1."""
    from pipeline.rig.learning.friction import FrictionAware, creep_weight

    settings = FrictionAware()
    t = np.arange(2000) * PERIOD
    speeds = np.array([settings.creep_speed, 3 * settings.creep_speed, 0.0, 0.0, 0.01, 0.0])
    ideal = t[:, None] * speeds[None, :]
    weight = creep_weight(ideal, PERIOD, np.array([True, True, True, False, True, False]), settings)
    np.testing.assert_allclose(weight[200:-200, :3], [[0.5, 0.9, 0.0]] * 1600, atol=1e-12)
    np.testing.assert_allclose(weight[:, 3], 1.0)
    assert weight[1000, 4] == pytest.approx(0.01**2 / (0.01**2 + settings.creep_speed**2))


def test_the_creep_learning_is_the_inverse_of_the_slow_lag_where_joints_creep() -> None:
    """Where w = 0 the creep learning of a sine e = sin(2πft) is γ·|1 + j2πfτ|/(1 + (f/f_c)⁴)·sin(2πft + atan(2πfτ))
    (hand: f = 0.5 Hz, τ = 0.4 s, f_c = 1 Hz, γ = 0.5 → amplitude 0.5·√(1 + 1.2566²)/1.0625 = 0.7557, lead
    51.5°), and a constant offset c of the error becomes γ·c (H(0) = γ; a first version added it unscaled, which
    pushed creeping joints by the whole offset at every update); where w = 1 it is 0; with γ = 0 it is off."""
    from pipeline.rig.learning.friction import FrictionAware, creep_learning

    settings = FrictionAware(creep_gain=0.5, creep_lag=0.4, creep_cutoff=1.0)
    t = np.arange(4000) * PERIOD
    f = 0.5
    offset = 3e-5
    error = np.repeat((offset + np.sin(2 * np.pi * f * t))[:, None], 6, axis=1)
    weight = np.zeros_like(error)
    weight[:, 5] = 1.0
    out = creep_learning(error, weight, PERIOD, settings)
    lead = math.atan(2 * math.pi * f * 0.4)
    amplitude = 0.5 * math.hypot(1.0, 2 * math.pi * f * 0.4) / (1.0 + 0.5**4)
    middle = slice(1000, 3000)
    np.testing.assert_allclose(out[middle, 0], 0.5 * offset + amplitude * np.sin(2 * np.pi * f * t[middle] + lead),
                               atol=2e-3)
    small = creep_learning(np.full_like(error, offset), weight, PERIOD, settings)
    np.testing.assert_allclose(small[middle, 0], 0.5 * offset, rtol=1e-6)
    assert amplitude == pytest.approx(0.7557, abs=1e-4)
    np.testing.assert_array_equal(out[:, 5], 0.0)
    np.testing.assert_array_equal(creep_learning(error, weight, PERIOD, FrictionAware(creep_gain=0.0)), 0.0)


def _reversing_plant(command: np.ndarray, amplitude: float) -> np.ndarray:
    """A synthetic arm: the linear model plus a Coulomb reversal error of size ``amplitude`` on joint 1, driven by
    the sign of its own (linear) speed — the reversal model's structure (4 Hz, off its fit grid)."""
    from pipeline.rig.reversal import ReversalModel, reversal_error

    linear = simulate_tracking(MODEL, command, PERIOD)
    model = ReversalModel((amplitude, 0.0, 0.0, 0.0, 0.0, 0.0), (4.0,) * 6)
    return linear + reversal_error(model, linear, PERIOD, 3e-4)


def test_the_friction_aware_step_solves_for_reversals_the_linear_step_assumes_repeat() -> None:
    """An arm with a reversal error (a = 50 µrad on joint 1; a slow sine reverses it every 2.5 s): the linear step
    assumes the reversal error repeats, but the update shifts the reversals, so the next play misses; the
    friction-aware step solves for the command on the model with the error moving. Its next play on that arm is
    closer to the ideal than the linear step's, by at least 2× on joint 1 (measured 4.4×: 0.70 against
    3.1 µrad RMS), and the model's prediction of that play is within a quarter of the linear miss. On a linear
    arm (no reversal error) it finds no reversal term and is the linear step, bit for bit."""
    from pipeline.rig.learning.friction import FrictionAware

    t = np.arange(10000) * PERIOD
    ideal = _motion(10000, seed=3)
    ideal[:, 0] = 0.02 * np.sin(2 * np.pi * 0.2 * t)
    measured = _reversing_plant(ideal, 50e-6)
    linear = learn(ideal, ideal, measured, PERIOD, MODEL, MODEL, UR_NAMES, check_measured=False)
    aware = learn(ideal, ideal, measured, PERIOD, MODEL, MODEL, UR_NAMES, check_measured=False,
                  friction=FrictionAware())
    assert aware.friction is not None and aware.friction.reversal.kept[0]
    inner = slice(1000, -1000)
    rms = {name: float(np.sqrt(np.mean((ideal - _reversing_plant(update.command, 50e-6))[inner, 0] ** 2)))
           for name, update in (("linear", linear), ("aware", aware))}
    assert rms["aware"] < 0.5 * rms["linear"], rms
    # the model's own prediction of that play is what the arm gives (the arm here is of the model's form)
    missed = aware.friction.predicted[inner, 0] - _reversing_plant(aware.command, 50e-6)[inner, 0]
    assert float(np.sqrt(np.mean(missed**2))) < 0.25 * rms["linear"]
    plain = simulate_tracking(MODEL, ideal, PERIOD)
    same = learn(ideal, ideal, plain, PERIOD, MODEL, MODEL, UR_NAMES, check_measured=False,
                 friction=FrictionAware())
    assert same.friction is not None and not same.friction.reversal.any
    np.testing.assert_array_equal(same.command, learn(ideal, ideal, plain, PERIOD, MODEL, MODEL, UR_NAMES,
                                                      check_measured=False).command)


def test_a_joint_that_got_worse_goes_halfway_back() -> None:
    """The step-size safeguard by hand: joint 1's speed error grew from the play before (its measured joint now
    oscillates at 2 Hz where before it had half the amplitude), joint 2's fell; joint 1's next command is the
    midpoint of the two last commands, joint 2 keeps the learned one."""
    from pipeline.rig.learning.safeguard import step_back

    t = np.arange(3000) * PERIOD
    ideal = np.zeros((3000, 2))
    wobble = np.sin(2 * np.pi * 2.0 * t)
    previous_measured = np.column_stack([1e-5 * wobble, 4e-5 * wobble])
    measured = np.column_stack([2e-5 * wobble, 1e-5 * wobble])
    previous_command = np.full((3000, 2), 1.0)
    played = np.full((3000, 2), 3.0)
    candidate = np.full((3000, 2), 7.0)
    back = step_back(ideal, played, measured, previous_command, previous_measured, candidate, PERIOD)
    assert back.joints == (0,)
    np.testing.assert_array_equal(back.command[:, 0], 2.0)
    np.testing.assert_array_equal(back.command[:, 1], 7.0)
    speed = 2 * np.pi * 2.0 * np.array([2e-5, 1e-5]) / np.sqrt(2)  # RMS of the derivative of a sine
    np.testing.assert_allclose(back.speed_error_rms, speed, rtol=1e-3)


# ------------------------------------------------------------------------------ the loop on the digital twin
# The twin (pipeline/rig/twin) is coupled rigid-body dynamics with armature, Coulomb + viscous + Stribeck friction,
# a cascaded servo with feed-forward from a ±20 % inertia model, torque saturation, delay and encoder
# quantisation. Variant "harder" (bandwidth −30 % on joints 2–3, +4 ms, Coulomb 5 % / static 8 % of the torque
# limit), seeded: parameters the loop never sees — it learns from the twin's joint log only, through the CSV
# reader, with the run's default rig model as its L.

SEED = 7


def _write_log(path: Path, t: np.ndarray, q: np.ndarray, names: tuple[str, ...]) -> Path:
    with path.open("w") as handle:
        handle.write("t," + ",".join(f"q_{n}" for n in names) + "\n")
        np.savetxt(handle, np.column_stack([t, q]), delimiter=",", fmt="%.12g")
    return path


def _loop(folder: Path, robot: str, scenario: str, mode: str, duration: float, iterations: int,
          friction: bool = True, linear_step: bool = False, drift_speed: float | None = None,
          drift_double: str | None = None) -> dict:
    """Run, then ``iterations`` times: play on the twin (``friction`` False: the same twin without friction),
    write the joint log, iterate (``linear_step``: the linear update alone, ``iterate(friction=None)``); finally
    play the last command once more. Returns the reports, the twin logs, the played commands and the folders.
    ``drift_speed``, ``drift_double``: the run's ``clik.drift_speed`` and ``clik.drift_double`` (None: the
    defaults of the gyro-mode null-space drift)."""
    from app.cli import main
    from pipeline.programs.rundir import load_run
    from pipeline.rig.learning.iterate import iterate
    from pipeline.rig.twin import play, twin_params

    params = folder / "params.json"
    drift = {"drift_speed": drift_speed, "drift_double": drift_double}
    clik = {"clik": {key: value for key, value in drift.items() if value is not None}}
    params.write_text(json.dumps({"scenario": {"duration": duration}, **clik}))
    run_dir = folder / "it0"
    assert main(["run", "--scenario", scenario, "--robot", robot, "--mode", mode, "--params", str(params),
                 "--out", str(run_dir), "--quiet"]) == 0
    twin = twin_params(robot, "harder", seed=SEED)
    twin = twin if friction else twin.without_friction()
    reports, logs, commands, folders = [], [], [], [run_dir]
    for k in range(iterations + 1):
        run = load_run(folders[-1])
        log = play(twin, run.t, np.asarray(run.command))
        logs.append(log)
        commands.append(np.asarray(run.command))
        if k == iterations:
            break
        names = tuple(json.loads((folders[-1] / "report.json").read_text())["robot"]["joint_names"])
        path = _write_log(folder / f"log{k}.csv", log.t, log.q, names)
        step = {"friction": None} if linear_step else {}
        result = iterate(folders[-1], path, folder / f"it{k + 1}", offset=0.0, **step)
        reports.append(result.report)
        folders.append(folder / f"it{k + 1}")
    return {"reports": reports, "logs": logs, "commands": commands, "folders": folders, "twin": twin}


CASES = {  # (robot, scenario, mode, duration s, iterations[, friction]): one full 60-s case, shorter windows for
    # the rest (the whole matrix, 60 s each, 5 iterations, both twin variants: bench/rig_loop.py)
    "ur10-braking-accel": ("ur10", "braking", "accel", 60.0, 2),
    "smart_six-braking-accel": ("smart_six", "braking", "accel", 60.0, 2),
    "smart_six-braking-gyro": ("smart_six", "braking", "gyro", 12.0, 3),
    # the cause, measured without the null-space drift (the drift takes the reversals of the pitch joints away)
    "smart_six-braking-gyro-linear": ("smart_six", "braking", "gyro", 12.0, 2, True, True, 0.0),
    "smart_six-braking-gyro-no-friction": ("smart_six", "braking", "gyro", 12.0, 2, False),
    "ur10-braking-gyro": ("ur10", "braking", "gyro", 12.0, 3),
    # the drift pattern before i18g: the middle pitch joint (3) at twice the speed, wrist 1 (4) at the speed
    "ur10-braking-gyro-middle": ("ur10", "braking", "gyro", 12.0, 3, True, False, None, "middle"),
}
_LOOPS: dict[str, dict] = {}


@pytest.fixture(scope="module")
def loops(tmp_path_factory: pytest.TempPathFactory):
    def get(name: str) -> dict:
        if name not in _LOOPS:
            _LOOPS[name] = _loop(tmp_path_factory.mktemp(name), *CASES[name])
        return _LOOPS[name]

    return get


def _history(case: dict) -> list[dict]:
    return case["reports"][-1]["loop"]["iterations"]


def _joint_errors(history: list[dict]) -> list[float]:
    return [float(np.sqrt(np.sum(np.square(entry["joint_rms_error_rad"])))) for entry in history]


@pytest.mark.parametrize("name", ["ur10-braking-accel", "smart_six-braking-accel"])
def test_the_loop_converges_on_the_harder_twin_in_accel_mode(loops, name: str) -> None:
    """Monotone: the joint error and the judged channels' NRMSE fall at every iteration; within the iterations
    fx and fy reach ≤ 3 % NRMSE and energetic coherence ≥ 0.95 (0.2–10 Hz, no time shift) on meas_*."""
    history = _history(loops(name))
    assert len(history) == CASES[name][4]
    errors = _joint_errors(history)
    assert all(b < a for a, b in zip(errors, errors[1:], strict=False)), errors
    for channel in ("fx", "fy"):
        values = [entry["channels"][channel]["nrmse"] for entry in history]
        assert all(b < a for a, b in zip(values, values[1:], strict=False)), (channel, values)
        assert values[-1] <= 0.03, (channel, values)
        assert history[-1]["channels"][channel]["energetic_coherence"] >= 0.95
    assert loops(name)["reports"][-1]["verdict_basis"]["basis"] == "measured"


def test_the_loop_in_gyro_mode_on_the_harder_twin_meets_two_percent(loops) -> None:
    """Gyro mode with friction (SMART SiX braking, 12 s, harder twin, the friction-aware step): after three
    updates wx/wy/wz ≤ 2 % on the play of the last command — judged twice: on the FK of the measured joints
    (meas_*, what the verdict uses) and on the twin's own gyro (its true joints and speeds, not through the
    encoder or the loop's kinematics: the independent oracle); wy falls at every play (measured before the
    gyro-mode null-space drift, ``clik.drift_speed`` 0: 9.74 → 2.72 → 2.48 → 1.80 %; the linear step,
    ``--linear-step``, gave 2.41 % after three updates on the same case). The run takes the default drift."""
    from pipeline.evaluation.metrics import MetricsParams, signal_metrics
    from pipeline.programs.rundir import load_run

    case = loops("smart_six-braking-gyro")
    history = _history(case)
    assert all(entry["learning_step"]["kind"] == "friction-aware" for entry in history)
    assert "np." not in history[0]["learning_step"]["text"] and "joints [" in history[0]["learning_step"]["text"]
    last = case["logs"][-1]
    run = load_run(case["folders"][0], with_imu=True)
    ideal = np.asarray(run.ideal)
    measured = _gyro_nrmse(case, ideal - np.asarray(last.q))
    own, _ = signal_metrics(np.asarray(run.reference_imu), last.readings, 1.0 / run.period, MetricsParams())
    wy = [entry["channels"]["wy"]["nrmse"] for entry in history] + [measured["wy"]]
    assert all(b < a for a, b in zip(wy, wy[1:], strict=False)), wy
    for channel in ("wx", "wy", "wz"):
        assert measured[channel] <= 0.02, (channel, measured)
        assert own[channel].nrmse <= 0.02, (channel, own[channel].nrmse)
        assert own[channel].energetic_coherence >= 0.95


def _twin_gyro(case: dict) -> dict[str, float]:
    """wx/wy/wz NRMSE of the twin's own gyro on the play of the last command against the run's reference."""
    from pipeline.evaluation.metrics import MetricsParams, signal_metrics
    from pipeline.programs.rundir import load_run

    run = load_run(case["folders"][0], with_imu=True)
    own, _ = signal_metrics(np.asarray(run.reference_imu), case["logs"][-1].readings, 1.0 / run.period,
                            MetricsParams())
    return {name: own[name].nrmse for name in ("wx", "wy", "wz")}


def test_the_ur10_gyro_loop_meets_two_percent_with_wrist_1_drifting_at_twice_the_speed(loops) -> None:
    """UR10 braking gyro (12 s, harder twin, three updates of the friction-aware step): with the default drift
    pattern — wrist 1 (joint 4), the pitch joint whose friction costs wy most, at twice ``drift_speed`` — wx/wy/wz
    ≤ 2 % on the twin's own gyro (the independent oracle) and on meas_*, wy falling at every play (measured, twin's
    own gyro: 8.15 → 2.54 → 1.62 → 1.26 %). The same case with the pattern before it (joint 3 at twice the speed,
    ``clik.drift_double`` "middle", the same speed) misses: wy 11.23 → 5.61 → 4.41 → 3.61 % — what this test
    guards (with "middle" as the default this test failed on wy 2.77 %, at 5 mrad/s)."""
    from pipeline.kinematics.clik import ClikParams
    from pipeline.kinematics.drift import drift_velocity
    from pipeline.kinematics.robots import load_robot

    robot = load_robot("ur10")
    b = drift_velocity(robot, np.asarray(robot.neutral_q), 0.005, "parallel", ClikParams().drift_double)
    assert np.abs(b[3]) == pytest.approx(0.010) and np.abs(b[1:3]).tolist() == pytest.approx([0.005, 0.005])
    case = loops("ur10-braking-gyro")
    history = _history(case)
    own = _twin_gyro(case)
    measured = _gyro_nrmse(case, _ideal(case) - np.asarray(case["logs"][-1].q))
    wy = [entry["channels"]["wy"]["nrmse"] for entry in history] + [measured["wy"]]
    assert all(b < a for a, b in zip(wy, wy[1:], strict=False)), wy
    for channel in ("wx", "wy", "wz"):
        assert own[channel] <= 0.02, (channel, own)
        assert measured[channel] <= 0.02, (channel, measured)
    before = _twin_gyro(loops("ur10-braking-gyro-middle"))
    assert before["wy"] > 0.025, before  # the case can fail: the old pattern leaves wy above 2 %


def _ideal(case: dict) -> np.ndarray:
    """The ideal joints q_* of the case's first run."""
    from pipeline.programs.rundir import load_run

    return np.asarray(load_run(case["folders"][0]).ideal)


def _gyro_nrmse(case: dict, error: np.ndarray) -> dict[str, float]:
    """wx/wy/wz NRMSE (the verdict's) of the virtual IMU of ideal − ``error`` against the run's reference."""
    from pipeline.evaluation.metrics import MetricsParams, signal_metrics
    from pipeline.kinematics.imu import virtual_imu
    from pipeline.kinematics.robots import load_robot
    from pipeline.programs.rundir import load_run

    run = load_run(case["folders"][0], with_imu=True)
    imu = virtual_imu(load_robot(run.robot), run.t, run.ideal - error, run.period)
    readings = np.hstack([imu.specific_force, imu.angular_rate])
    channels, _ = signal_metrics(np.asarray(run.reference_imu), readings, 1.0 / run.period, MetricsParams())
    return {name: channels[name].nrmse for name in ("wx", "wy", "wz")}


def _linear_prediction(case: dict, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e_k, e_{k+1} measured, e_{k+1} as the loop's linear model predicts it: e_k − P̂(u_{k+1} − u_k)), with
    e = ideal − measured joints and P̂ the tracking model the loop learned with (report.json loop.tracking)."""
    from pipeline.programs.rundir import load_run

    ideal = np.asarray(load_run(case["folders"][0]).ideal)
    tracking = case["reports"][-1]["loop"]["tracking"]
    model = TrackingModel(tracking["delay_s"], tuple(tracking["natural_frequency_hz"]), tuple(tracking["damping"]))
    before, after = (ideal - np.asarray(case["logs"][i].q) for i in (k, k + 1))
    change = simulate_tracking(model, case["commands"][k + 1], PERIOD) - simulate_tracking(model,
                                                                                            case["commands"][k], PERIOD)
    return before, after, before - change


def _nonlinear_share(before: np.ndarray, after: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Per joint: RMS of (the measured change of the error − the predicted change) / RMS of the predicted change."""
    expected = predicted - before
    return np.sqrt(np.mean((after - predicted) ** 2, axis=0)) / np.sqrt(np.mean(expected**2, axis=0))


def test_without_friction_the_gyro_loop_meets_two_percent_and_the_arm_answers_as_the_model_says(loops) -> None:
    """The cause of the wy stall, half one: the same twin without friction (12-s SMART SiX braking) reaches
    wx/wy/wz ≤ 2 % after one iteration, and the change of its joint error after an update is the one the loop's
    linear model predicts (mismatch < 40 % of the change, measured 3–27 %). So neither the Q cutoff nor the
    joint-space error (its map to wy) limits the loop."""
    case = loops("smart_six-braking-gyro-no-friction")
    history = _history(case)
    assert history[0]["channels"]["wy"]["nrmse"] > 0.05  # the model-only command misses it (measured 7.9 %)
    for channel in ("wx", "wy", "wz"):
        assert history[1]["channels"][channel]["nrmse"] <= 0.02, (channel, history[1]["channels"][channel])
    share = _nonlinear_share(*_linear_prediction(case, 1))
    assert np.all(share < 0.4), share
    departure = history[1]["model_departure"]["wy"]  # what iterate itself says about the same thing
    assert departure["measured"] <= 1.3 * departure["predicted"], departure
    assert not any("departed" in text for report in case["reports"] for text in report["verdict"]["warnings"])


def test_with_friction_the_error_moves_with_the_command_so_wy_stalls(loops) -> None:
    """The cause, half two (harder twin, friction 5 % Coulomb / 8 % static, 12-s braking, the linear step ``iterate
    --linear-step``, no null-space drift: ``clik.drift_speed`` 0): after a learning update the joint error changes
    by something else than the linear model predicts — the mismatch is at least half of the predicted change on
    every joint (measured 60–97 %; wy 3.0 % where 1.05 % was predicted) — because friction at the ~100 velocity
    reversals per joint and minute, and the stick–slip of the nearly still joints, depend on the command itself. The
    model predicted wy ≤ 2 % for the next play; the twin gave more than twice that."""
    case = loops("smart_six-braking-gyro-linear")
    before, after, predicted = _linear_prediction(case, 1)
    share = _nonlinear_share(before, after, predicted)
    assert np.all(share > 0.5), share
    assert _gyro_nrmse(case, predicted)["wy"] <= 0.02
    assert _gyro_nrmse(case, after)["wy"] > 2 * _gyro_nrmse(case, predicted)["wy"]
    # iterate's own prediction of that play (report.json predicted_next, the IMU of qa_*) is the same figure, and
    # the next iterate names the departure
    history = _history(case)
    assert history[1]["predicted_next"]["wy"] == pytest.approx(_gyro_nrmse(case, predicted)["wy"], rel=0.05)
    departure = history[1]["model_departure"]  # play 1 against what iteration 0 predicted for it
    assert departure["wy"]["measured"] > 2 * departure["wy"]["predicted"]
    assert any("departed from the model" in text for text in case["reports"][1]["verdict"]["warnings"])


@pytest.mark.parametrize("name", ["ur10-braking-accel", "smart_six-braking-accel"])
def test_every_iterate_stays_inside_the_limits_and_torques(loops, name: str) -> None:
    """Independent of the checker the loop runs: every command played stays inside the robot's position,
    speed and acceleration limits by finite differences, and the twin never saturates a motor."""
    from pipeline.kinematics.robots import load_robot
    from pipeline.programs.rundir import load_run

    case = loops(name)
    robot = load_robot(CASES[name][0])
    for folder, log in zip(case["folders"], case["logs"], strict=True):
        command = np.asarray(load_run(folder).command)
        period = 0.002
        speed = np.diff(command, axis=0) / period
        acceleration = np.diff(command, 2, axis=0) / period**2
        assert np.all(command >= robot.q_min) and np.all(command <= robot.q_max)
        assert np.all(np.abs(speed) <= robot.v_max * 1.0001)
        assert np.all(np.abs(acceleration) <= robot.a_max * 1.0001)
        assert log.saturated is None or int(np.sum(log.saturated)) == 0
        assert np.all(np.abs(log.torque) <= np.asarray(case["twin"].torque_limit) + 1e-9)


def test_the_next_program_builds_from_the_iterated_folder(loops, tmp_path: Path) -> None:
    """`workbench program --run DIR2` exports the learned command (cmd_ of DIR2) and the checker passes it."""
    from app.cli import main
    from pipeline.programs.export import read_program
    from pipeline.programs.rundir import load_run

    case = loops("smart_six-braking-accel")
    folder = case["folders"][-1]
    out = tmp_path / "next.c4g"
    assert main(["program", "--run", str(folder), "--format", "c4g", "--out", str(out), "--quiet"]) == 0
    program = read_program(out)
    run = load_run(folder)
    start, stop = program.metadata["phases"]["replay"]
    assert program.metadata["replayed_columns"] == "cmd_<joint>" and stop - start == run.n
    np.testing.assert_allclose(np.asarray(program.q)[start:stop], run.command, atol=1e-8)  # 9 decimals of a degree
    learned = np.asarray(run.command) - np.asarray(run.feedforward)
    assert np.max(np.abs(learned)) > 1e-5  # the learned part is there: not the source run's command again


def test_the_verdict_says_what_it_stands_on(loops) -> None:
    case = loops("smart_six-braking-accel")
    before = json.loads((case["folders"][0] / "report.json").read_text())
    assert before["verdict_basis"]["basis"] == "predicted"
    assert before["verdict_basis"]["text"].startswith("predicted (model robot_default:smart_six")
    assert "not yet checked against a measured run" in before["verdict_basis"]["text"]
    assert any("friction" in spot for spot in before["verdict_basis"]["model_blind_spots"])
    after = json.loads((case["folders"][-1] / "report.json").read_text())
    assert after["verdict_basis"]["text"].startswith("measured")
    assert after["verdict"] == after["metrics"]["verdict"]


def test_the_iteration_table_is_one_set_of_rows_for_the_cli_and_the_tab() -> None:
    """One definition of the joint error for both views: √(Σ_j RMS_j²) over the joints — per-joint RMS of
    3 and 4 mrad give 5.0000 mrad (not the largest joint's 4, nor the sum 7); NRMSE in percent, coherence as is,
    n/a where a channel has no figure. The CLI's text and the tab's markdown carry the same cells."""
    from app.iterate_cli import summary_lines
    from pipeline.rig.learning.table import iteration_table

    entry = {"iteration": 0, "offset_s": -0.0015, "q_cutoff_hz": 15.0,
             "joint_rms_error_rad": [0.003, 0.004, 0.0, 0.0, 0.0, 0.0],
             "update_rms_rad": [0.0, 0.0, 0.0, 0.0, 0.0012, 0.0016],
             "channels": {"wx": {"nrmse": 0.0123, "energetic_coherence": 0.9876},
                          "wy": {"nrmse": None, "energetic_coherence": None}}}
    report = {"loop": {"iterations": [entry]}, "metrics": {"judged_channels": ["wx", "wy"]},
              "verdict": {"passed": False, "failures": ["wy: no figure"], "warnings": ["learning: a warning"]},
              "verdict_basis": {"text": "measured (meas_* = …)"}}
    table = iteration_table(report)
    assert table.rows == (("0", "-1.50", "15.0", "5.0000", "2.0000", "1.23 %", "n/a", "0.988", "n/a"),)
    assert table.header[3] == "joint error (mrad)" and "√(Σ_j RMS_j²) over the joints" in table.definition
    text = summary_lines(report)
    assert text.splitlines()[1] == " | ".join(table.rows[0])
    assert "FAIL measured (meas_* = …)" in text and "  fail: wy: no figure" in text and "warning: learning" in text
    markdown = table.markdown()
    assert "| " + " | ".join(table.rows[0]) + " |" in markdown and "**FAIL** — measured" in markdown
    assert table.definition in text and table.definition in markdown


# ----------------------------------------------------------------------------------- gains, CLI refusals


def test_a_large_precompensation_gain_is_a_warning_naming_joint_and_frequency() -> None:
    """Joints 2–3 identified at 7 Hz (ζ 0.7): at 10 Hz, where the inverse is exact, |C| = 1/|G| ≥
    |1 − r² + 2jζr| = 2.25 (r = 10/7; the ZOH lag is a little slower still), above the default limit 2. The
    default SMART SiX model (12 Hz) peaks near 1/|G(15 Hz)| ≈ 1.8: no warning."""
    from pipeline.rig.defaults import default_model
    from pipeline.rig.precompensation import gain_warnings, joint_peak_gains

    model = TrackingModel(0.019, (15.0, 7.0, 7.0, 15.0, 15.0, 15.0), (0.7,) * 6)
    peaks = joint_peak_gains(model, PERIOD, 15.0)
    r = 10.0 / 7.0
    assert peaks[1][0] >= abs(1 - r * r + 2j * 0.7 * r) > 2.0
    warnings = gain_warnings("pre-compensation", peaks, UR_NAMES, 2.0)
    assert len(warnings) == 2
    assert warnings[0].startswith("joint 2 (shoulder_lift_joint): pre-compensation gain")
    assert f"at {peaks[1][1]:.1f} Hz" in warnings[0] and "thresholds.max_command_gain 2" in warnings[0]
    assert gain_warnings("pre-compensation", joint_peak_gains(default_model("smart_six").model, PERIOD, 15.0),
                         UR_NAMES, 2.0) == []


def test_iterate_refuses_a_wrong_rig_model_and_writes_nothing(loops, tmp_path: Path, capsys) -> None:
    from app.cli import main

    case = loops("smart_six-braking-accel")
    wrong = tmp_path / "rig.json"
    wrong.write_text(json.dumps({"rig": {"model": "second_order", "delay": 0.4, "natural_frequency": [12.0] * 6,
                                          "damping": [0.7] * 6}}))
    out = tmp_path / "next"
    code = main(["iterate", "--run", str(case["folders"][0]), "--measured", str(case["folders"][0].parent /
                 "log0.csv"), "--out", str(out), "--rig", str(wrong), "--offset", "0"])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert "no convergence for joint" in err and " Hz" in err and err.count("\n") == 1
    code = main(["iterate", "--run", str(case["folders"][0]), "--measured", str(tmp_path / "missing.csv"),
                 "--out", str(out)])
    assert code == 2 and not out.exists()


# -------------------------------------------------------------------------------------- the Rig loop view


def test_the_rig_loop_view_iterates_an_uploaded_log_and_builds_the_next_program(tmp_path: Path) -> None:
    """Through the workbench: start from the run on screen, upload the twin's joint log, iterate, read the table,
    build the next program; a broken upload is refused in one line and writes nothing."""
    import dataclasses
    import socket

    import viser

    from app.workbench import build_workbench
    from pipeline.files.params import ParameterSet
    from pipeline.programs.rundir import load_run
    from pipeline.rig.twin import play, twin_params

    params = dataclasses.replace(ParameterSet(), scenario=dataclasses.replace(ParameterSet().scenario,
                                                                               name="braking", duration=14.0))
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    workbench = build_workbench(server, params, sessions_dir=tmp_path / "sessions")
    try:
        assert workbench.wait(60)
        view = workbench.rig_loop
        assert view.start()
        run = load_run(view.folders[0])
        log = play(twin_params("smart_six", "harder", seed=SEED), run.t, np.asarray(run.command))
        text = "t," + ",".join(f"q_joint_{j + 1}" for j in range(6)) + "\n" + "\n".join(
            ",".join(f"{v:.12g}" for v in (t, *q)) for t, q in zip(log.t, log.q, strict=True)) + "\n"
        assert not view.use_log("broken.csv", b"t,q_joint_1\n0,nan\n") or not view.begin() or view.wait(60)
        assert view.use_log("arm.csv", text.encode())
        view.offset.value = "0"
        assert view.begin()
        assert view.wait(120)
        assert view.error is None, view.error
        assert len(view.folders) == 2 and (view.folders[1] / "report.json").is_file()
        assert "| 0 |" in view.table_md.content and "measured (meas_*" in view.table_md.content
        # the overlay follows the app's one unit choice (1° = π/180 rad), like the Plots panel
        from app.units import SENSOR_UNITS

        wx = view.overlay[2]
        assert wx.axes[1]["label"] == "wx (rad/s)"
        measured_si = np.asarray(wx.data[2]).copy()
        assert workbench.units.set(SENSOR_UNITS.label) and wx.axes[1]["label"] == "wx (°/s)"
        np.testing.assert_allclose(wx.data[2], measured_si * 180.0 / np.pi, rtol=1e-12)
        filename, content = view.program()
        assert filename.endswith(".c4g") and content.startswith(b"#")
        # the next play, with a reference IMU on the flange: its recording is learned from (iterate --imu)
        from pipeline.rig.twin.files import write_twin_outputs

        run = load_run(view.folders[1])
        paths = write_twin_outputs(play(twin_params("smart_six", "harder", seed=SEED), run.t,
                                        np.asarray(run.command)), tmp_path / "play1.csv", "it1")
        assert view.use_log("play1.csv", paths["joints"].read_bytes())
        assert view.use_imu("flange imu.csv", paths["imu"].read_bytes())
        assert "flange_imu.csv" in view.imu_md.content and view.imu_forget.visible
        assert view.begin() and view.wait(120) and view.error is None, view.error
        report = json.loads((view.folders[2] / "report.json").read_text())
        signal = report["loop"]["iterations"][-1]["error_signal"]
        assert signal != "encoders", "the uploaded IMU recording was not learned from"
        assert signal["from"] == "imu recording" and signal["source"].endswith("flange_imu.csv")
        assert "learned from the IMU recording **flange_imu.csv**" in view.status_md.content
        assert str(tmp_path) not in view.status_md.content + view.imu_md.content  # no server path on the page
        view.forget_imu()
        assert view.imu_path is None and not view.imu_forget.visible and view.imu_md.content == ""
        assert view.use_log("broken.csv", b"t,q_joint_1\n0,nan\n")
        assert view.begin() and view.wait(60)
        assert view.error is not None and "\n" not in view.error and len(view.folders) == 3
    finally:
        workbench.close()
        server.stop()
