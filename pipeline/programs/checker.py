"""The program checker: is a joint program safe to send?  Run on every export before writing, and on any file by
``workbench check-program FILE``.

Checks, on the URDF joint angles read back from the file (the controller convention undone), with velocity and
acceleration from finite differences of the positions — never the trajectory generator's own output:

1. timing: uniform at the stated controller period;
2. start at home, at rest (the first step no larger than the acceleration limit allows from standstill);
3. position limits of the robot model (:func:`pipeline.kinematics.robots.load_robot`; never hard-coded here);
4. continuity: no jump — a step larger than the speed limit allows in one period that is also a velocity change
   of more than that allowance within one period (a teleport, not a fast move);
5. speed: central differences (q_{k+1} − q_{k−1})/2T within the velocity limit;
6. acceleration: (q_{k+1} − 2q_k + q_{k−1})/T² within the acceleration limit;
7. end at home, at rest;
8. torque: the joint torques of the payload-carrying arm along the same finite-difference (q, q̇, q̈), by the
   rig's inverse dynamics (:func:`pipeline.rig.torques.joint_torques`, pinocchio RNEA with the payload on the
   flange), against ``RobotSpec.torque_limits`` where published (UR: the ur_description efforts); where no limit is
   published only the peak is reported ("not published");
9. payload moment: the payload's share of the torque against the wrist's allowable moments
   (``RobotSpec.payload_moment_limits``, SMART SiX axes 4/5/6 11.7/11.7/5.8 N·m).

Which limit refuses and which only warns is the robot's limit policy (:mod:`pipeline.kinematics.limit_policy`,
issue 24): published limits (position, speed, torque, payload moment) refuse; an estimated acceleration limit
gives a warning (``warnings``, with the joint, its peak and the estimate) unless ``strict_limits`` — or unless
nothing published guards the joint's dynamics (no torque, payload-moment or acceleration limit: SMART SiX joints
1–3), where the estimate refuses and the violation says why.  Every message names the limit's source.

Tolerances are those of the file's resolution (a written quantum δ gives velocity noise ≤ δ/T and acceleration
noise ≤ 4δ/T²) plus 1e-9 relative.  The first violation in time is reported (at equal times, in the order above).
The payload is the one the program states (its header's ``payload`` field, written from the run's
``rig.payload``), else the default sensor + bracket (:class:`pipeline.rig.params.PayloadParams`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from pipeline.kinematics.limit_policy import LimitKind, LimitPolicy, limit_policy
from pipeline.rig.params import PayloadParams

if TYPE_CHECKING:  # numba (compiled inverse dynamics) and pinocchio (the robot model): imported on first use
    from pipeline.kinematics.robots import Robot
    from pipeline.rig.torques import TorqueResult

HEAVY_MODULES = ("pipeline.kinematics.robots", "pipeline.rig.torques", "pipeline.programs.fixedtext",
                 "pipeline.programs.limitpass")
"""Modules that import pinocchio or numba, imported only where used (the robot model, the checker's compiled RNEA,
the c4g / ur text writer, the checker's limit pass): an export imports them on a thread while it reads the run's
tables (:func:`import_modules`, issue 23)."""


def import_modules(names: tuple[str, ...]) -> None:
    """Import ``names`` and run the ``warm_up()`` of those that have one (on a worker thread: imports and numba's
    first cache load hold the GIL, pyarrow's CSV parse does not)."""
    import importlib

    for name in names:
        module = importlib.import_module(name)
        if hasattr(module, "warm_up"):
            module.warm_up()

RELATIVE_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class ProgramFile:
    """A program as read back from a file: URDF joint angles (rad) at ``period`` seconds per row."""

    format: str
    robot: str
    period: float
    q: np.ndarray  # (M, 6) URDF rad
    home: np.ndarray  # (6,) URDF rad, as the file states it
    quantum: float = 0.0  # rad, resolution of the written angles
    t: np.ndarray | None = None  # explicit times, when the format carries them
    metadata: dict = field(default_factory=dict)
    payload: PayloadParams | None = None  # what the arm carries; None: the header's ``payload``, else the default


@dataclass(frozen=True)
class CheckResult:
    """Verdict of :func:`check_program`; ``violation`` is one line (None when the program passes)."""

    passed: bool
    violation: str | None
    duration: float
    peak_speed: tuple[float, ...]  # rad/s per joint
    peak_acceleration: tuple[float, ...]  # rad/s² per joint
    speed_ratio: tuple[float, ...]  # peak / limit per joint
    acceleration_ratio: tuple[float, ...]
    min_position_margin: tuple[float, ...]  # rad, closest approach to a limit per joint
    joint_names: tuple[str, ...]
    peak_torque: tuple[float, ...] = ()  # N·m per joint, arm + payload
    peak_torque_time: tuple[float, ...] = ()  # s
    torque_limit: tuple[float | None, ...] = ()  # N·m, None = not published
    torque_limit_source: str = ""
    payload_peak: tuple[float, ...] = ()  # N·m per joint, the payload's share
    payload_limit: tuple[float | None, ...] = ()  # N·m, allowable payload moment (None = not published)
    payload_mass: float = 0.0  # kg
    warnings: tuple[str, ...] = ()  # limits exceeded that do not refuse (estimates under the limit policy)
    limit_policy: str = ""  # the limit policy and every limit's source, one line

    def torque_text(self, j: int) -> str:
        """``peak torque 12.3 N·m (45.6 % of 27 N·m)`` or ``… (limit not published)``; payload moment with it."""
        limit = self.torque_limit[j]
        peak = self.peak_torque[j]
        share = "limit not published" if limit is None else f"{100 * peak / limit:.1f} % of {limit:g} N·m"
        text = f"peak torque {peak:.2f} N·m ({share})"
        allowable = self.payload_limit[j]
        if allowable is not None:
            text += (f", payload moment {self.payload_peak[j]:.2f} N·m ({100 * self.payload_peak[j] / allowable:.1f} % "
                     f"of the allowable {allowable:g} N·m)")
        return text

    def lines(self) -> list[str]:
        """Human-readable duration and peaks, one joint per line."""
        out = [f"duration {self.duration:.3f} s"]
        for j, name in enumerate(self.joint_names):
            out.append(
                f"  {name}: peak speed {np.degrees(self.peak_speed[j]):.2f}°/s ({100 * self.speed_ratio[j]:.1f} % "
                f"of limit), peak acceleration {np.degrees(self.peak_acceleration[j]):.1f}°/s² "
                f"({100 * self.acceleration_ratio[j]:.1f} %), closest to a position limit "
                f"{np.degrees(self.min_position_margin[j]):.2f}°"
                + (f", {self.torque_text(j)}" if self.peak_torque else "")
            )
        if self.peak_torque:
            out.append(f"torques with a {self.payload_mass:g} kg payload; limits: {self.torque_limit_source}")
        out += [f"warning: {warning}" for warning in self.warnings]
        if self.limit_policy:
            out.append(f"limits: {self.limit_policy}")
        return out

    def to_dict(self) -> dict:
        return {
            "passed": self.passed,
            "violation": self.violation,
            "duration_s": self.duration,
            "joints": {
                name: {
                    "peak_speed_rad_s": self.peak_speed[j],
                    "peak_speed_ratio": self.speed_ratio[j],
                    "peak_acceleration_rad_s2": self.peak_acceleration[j],
                    "peak_acceleration_ratio": self.acceleration_ratio[j],
                    "min_position_margin_rad": self.min_position_margin[j],
                    **({
                        "peak_torque_nm": self.peak_torque[j],
                        "peak_torque_time_s": self.peak_torque_time[j],
                        "torque_limit_nm": self.torque_limit[j],  # None: not published
                        "payload_moment_nm": self.payload_peak[j],
                        "payload_moment_limit_nm": self.payload_limit[j],
                    } if self.peak_torque else {}),
                }
                for j, name in enumerate(self.joint_names)
            },
            "payload_mass_kg": self.payload_mass,
            "torque_limit_source": self.torque_limit_source,
            "warnings": list(self.warnings),
            "limit_policy": self.limit_policy,
        }


def _first(mask: np.ndarray) -> tuple[int, int] | None:
    """(row, joint) of the first True of a (rows, joints) mask, or None (one pass over the flat mask: row-major
    order is time first, then joint)."""
    flat = np.ascontiguousarray(mask).reshape(-1)
    k = int(np.argmax(flat)) if flat.size else 0
    if not flat.size or not flat[k]:
        return None
    row, joint = divmod(k, mask.shape[1])
    return int(row), int(joint)


TORQUE_THREADS = 2
"""Threads the checker's inverse dynamics runs on (samples are independent and the compiled RNEA releases the GIL:
the two cores of the lab PC this is measured on)."""

TORQUE_CHUNK: int | None = None
"""Rows of one RNEA block for the split above (None: :data:`pipeline.rig.torques.CHUNK`, read when the torques run, so
that importing the checker does not import numba; a test sets a smaller one)."""


def program_torques(robot: Robot, payload: PayloadParams, period: float, q: np.ndarray, speed: np.ndarray,
                    acceleration: np.ndarray) -> list[tuple[int, TorqueResult]]:
    """:func:`pipeline.rig.torques.joint_torques` of the rows of ``q`` (t = k·period), as (first row, result) of
    consecutive parts computed on TORQUE_THREADS threads (one part for a short program)."""
    from concurrent.futures import ThreadPoolExecutor

    from pipeline.rig import torques

    chunk = torques.CHUNK if TORQUE_CHUNK is None else TORQUE_CHUNK
    n = q.shape[0]
    parts = TORQUE_THREADS if n >= 2 * chunk else 1
    edges = [n * i // parts for i in range(parts + 1)]

    def part(i: int) -> tuple[int, TorqueResult]:
        rows = slice(edges[i], edges[i + 1])
        return edges[i], torques.joint_torques(robot, payload, np.arange(edges[i], edges[i + 1]) * period, q[rows],
                                               speed[rows], acceleration[rows])

    if parts == 1:
        return [part(0)]
    with ThreadPoolExecutor(max_workers=parts) as pool:
        return list(pool.map(part, range(parts)))


def _joined_peaks(parts: list[tuple[tuple[float, ...], tuple[float, ...]]]) -> tuple[tuple[float, ...], ...]:
    """Peak |value| per joint and its time over consecutive parts (the first occurrence wins, as in one pass)."""
    peak, time = list(parts[0][0]), list(parts[0][1])
    for values, times in parts[1:]:
        for j, value in enumerate(values):
            if value > peak[j]:
                peak[j], time[j] = value, times[j]
    return tuple(peak), tuple(time)


def check_program(
    q: np.ndarray,
    period: float,
    robot: Robot | str,
    home: np.ndarray,
    quantum: float = 0.0,
    t: np.ndarray | None = None,
    payload: PayloadParams | None = None,
    strict_limits: bool = False,
) -> CheckResult:
    """Check a joint program (M, 6) in URDF radians at ``period`` s against ``robot``'s limits and ``home``,
    carrying ``payload`` (None: the default sensor + bracket) for the torque checks; ``strict_limits``: every
    estimated limit refuses (see the module docstring)."""
    from pipeline.kinematics.robots import load_robot

    payload = PayloadParams() if payload is None else payload
    robot = load_robot(robot) if isinstance(robot, str) else robot
    policy = limit_policy(robot, strict_limits)
    warnings: list[str] = []
    q = np.asarray(q, dtype=float)
    home = np.asarray(home, dtype=float)
    names = robot.joint_names
    q_min, q_max = np.asarray(robot.q_min), np.asarray(robot.q_max)
    v_max, a_max = np.asarray(robot.v_max), np.asarray(robot.a_max)
    n = q.shape[0]
    T = period
    position_tolerance = quantum + 1e-12
    speed_tolerance = quantum / T + RELATIVE_TOLERANCE * v_max
    acceleration_tolerance = 4.0 * quantum / T**2 + RELATIVE_TOLERANCE * a_max

    def deg(value: float) -> str:
        return f"{np.degrees(value):.3f}°"

    candidates: list[tuple[float, int, str]] = []  # (time, priority, message)

    if t is not None:
        t = np.asarray(t, dtype=float)
        steps = np.diff(t)
        bad = np.flatnonzero(np.abs(steps - T) > 1e-6 * T + 1e-9)
        if bad.size:
            k = int(bad[0])
            candidates.append((float(t[k]), 0, f"timing: row {k + 1} is {steps[k] * 1e3:.3f} ms after the previous "
                               f"one at t = {t[k]:.3f} s, not the controller period {T * 1e3:g} ms"))

    offset = np.abs(q[0] - home)
    if np.any(offset > position_tolerance):
        j = int(np.argmax(offset > position_tolerance))
        candidates.append((0.0, 1, f"start: {names[j]} starts at {deg(q[0, j])}, not at home {deg(home[j])} "
                           "(URDF convention); the program must start at home"))
    if n >= 2:
        rest_step = a_max * T * T + 2 * quantum
        if np.any(np.abs(q[1] - q[0]) > rest_step + 1e-12):
            j = int(np.argmax(np.abs(q[1] - q[0]) > rest_step + 1e-12))
            candidates.append((0.0, 1, f"start: {names[j]} is already moving at t = 0 s "
                               f"({np.degrees((q[1, j] - q[0, j]) / T):.2f}°/s); the program must start at rest"))

    # checks 3-6 and the peaks in one compiled pass over q (pipeline/programs/limitpass.py: the values of the numpy
    # formulation, bit for bit)
    from pipeline.programs.limitpass import first_of, limit_pass

    passed = limit_pass(q, T, q_min - position_tolerance, q_max + position_tolerance, v_max * T + 2 * quantum,
                        v_max + speed_tolerance, a_max + acceleration_tolerance)
    speed, acceleration = passed.speed, passed.acceleration
    # torques along the same finite differences (rows 0 and M−1 at rest, as the start/end checks demand), computed
    # on their threads while this one words the verdicts below (the compiled RNEA releases the GIL)
    from concurrent.futures import ThreadPoolExecutor

    torque_pool = ThreadPoolExecutor(max_workers=1)
    torque_parts = torque_pool.submit(program_torques, robot, payload, T, q, speed, acceleration)
    torque_pool.shutdown(wait=False)  # the thread ends with its one task
    hit = first_of(passed.position_row)
    if hit is not None:
        k, j = hit
        limit = q_min[j] if q[k, j] < q_min[j] - position_tolerance else q_max[j]
        candidates.append((k * T, 2, f"position: {names[j]} at {deg(q[k, j])} passes its limit {deg(limit)} at "
                           f"t = {k * T:.3f} s (URDF convention; {policy.limit('position', j).source})"))
    hit = first_of(passed.jump_row)
    if hit is not None:
        k, j = hit
        candidates.append((k * T, 3, f"continuity: {names[j]} jumps {deg(q[k + 1, j] - q[k, j])} in one "
                           f"{T * 1e3:g} ms cycle at t = {k * T:.3f} s (its speed limit allows {deg(v_max[j] * T)})"))
    refuses = policy.hard_mask("velocity", "checker")
    hit = first_of(passed.speed_row, refuses)
    warnings += _estimate_warnings(policy, "velocity", (passed.speed_row >= 0) & ~refuses, passed.peak_speed,
                                   passed.peak_speed_row, T)
    if hit is not None:
        k, j = hit
        candidates.append((k * T, 4, f"speed: {names[j]} moves at {np.degrees(speed[k, j]):.2f}°/s at t = "
                           f"{k * T:.3f} s, over its limit {np.degrees(v_max[j]):.2f}°/s "
                           f"({policy.limit('velocity', j).source})"))
    refuses = policy.hard_mask("acceleration", "checker")
    hit = first_of(passed.acceleration_row, refuses)
    if hit is not None:
        k, j = hit
        candidates.append((k * T, 5, f"acceleration: {names[j]} accelerates at {np.degrees(acceleration[k, j]):.1f}"
                           f"°/s² at t = {k * T:.3f} s, over its limit {np.degrees(a_max[j]):.1f}°/s² "
                           f"({_why_hard(policy, j)})"))
    warnings += _estimate_warnings(policy, "acceleration", (passed.acceleration_row >= 0) & ~refuses,
                                   passed.peak_acceleration, passed.peak_acceleration_row, T)

    offset = np.abs(q[-1] - home)
    end_time = (n - 1) * T
    if np.any(offset > position_tolerance):
        j = int(np.argmax(offset > position_tolerance))
        candidates.append((end_time, 6, f"end: {names[j]} ends at {deg(q[-1, j])}, not at home {deg(home[j])} at "
                           f"t = {end_time:.3f} s (URDF convention); the program must end at home"))
    if n >= 2:
        rest_step = a_max * T * T + 2 * quantum
        if np.any(np.abs(q[-1] - q[-2]) > rest_step + 1e-12):
            j = int(np.argmax(np.abs(q[-1] - q[-2]) > rest_step + 1e-12))
            candidates.append((end_time, 6, f"end: {names[j]} is still moving at the last row (t = {end_time:.3f} s);"
                               " the program must end at rest"))

    parts = torque_parts.result()
    torques = parts[0][1]
    for priority, label, key, kind, what in (
        (7, "torque", "torque", "torque", f"its limit ({torques.limit_source})"),
        (8, "payload moment", "payload_torque", "payload_moment",
         f"the allowable payload moment ({torques.payload_limit_source})"),
    ):
        # the policy's bound: the published limit where there is one (None = not published: only reported)
        bound = np.array([limit.value if limit.hard_for("checker") else np.inf for limit in policy.of_kind(kind)])
        if not np.any(np.isfinite(bound)):
            continue
        for start, part in parts:  # in time order: the first violation of the program
            values = getattr(part, key)
            hit = _first(np.abs(values) > bound * (1.0 + RELATIVE_TOLERANCE))
            if hit is not None:
                k, j = hit
                candidates.append(((start + k) * T, priority, f"{label}: {names[j]} needs {abs(values[k, j]):.2f} "
                                   f"N·m at t = {(start + k) * T:.3f} s, over {what} {bound[j]:g} N·m, with a "
                                   f"{payload.mass:g} kg payload"))
                break
    peak_torque, peak_torque_time = _joined_peaks([(part.peak, part.peak_time) for _, part in parts])
    payload_peak, _ = _joined_peaks([(part.payload_peak, part.payload_peak_time) for _, part in parts])

    peak_speed, peak_acceleration = passed.peak_speed, passed.peak_acceleration
    margin = np.minimum(passed.q_min - q_min, q_max - passed.q_max)
    violation = None
    if candidates:
        violation = min(candidates, key=lambda c: (c[0], c[1]))[2]
    return CheckResult(
        passed=violation is None,
        violation=violation,
        duration=end_time,
        peak_speed=tuple(float(v) for v in peak_speed),
        peak_acceleration=tuple(float(v) for v in peak_acceleration),
        speed_ratio=tuple(float(v) for v in peak_speed / v_max),
        acceleration_ratio=tuple(float(v) for v in peak_acceleration / a_max),
        min_position_margin=tuple(float(v) for v in margin),
        joint_names=names,
        peak_torque=peak_torque,
        peak_torque_time=peak_torque_time,
        torque_limit=torques.limit,
        torque_limit_source=torques.limit_source,
        payload_peak=payload_peak,
        payload_limit=torques.payload_limit,
        payload_mass=float(payload.mass),
        warnings=tuple(warnings),
        limit_policy=policy.summary(),
    )


def _why_hard(policy: LimitPolicy, joint: int) -> str:
    """The source of a refusing acceleration limit and, for an estimate, why it refuses."""
    limit = policy.limit("acceleration", joint)
    if limit.published:
        return limit.source
    return f"{limit.source}; {limit.reason}"


def _estimate_warnings(policy: LimitPolicy, kind: LimitKind, over: np.ndarray, peaks: np.ndarray,
                       peak_rows: np.ndarray, period: float) -> list[str]:
    """One warning per joint whose estimated ``kind`` limit is exceeded but does not refuse (``over``, per joint):
    its peak (``peaks`` at ``peak_rows``), when, and the estimate with its source."""
    unit, label = {"velocity": ("°/s", "speed"), "acceleration": ("°/s²", "acceleration")}[kind]
    out = []
    for j in np.flatnonzero(over):
        limit = policy.limit(kind, int(j))
        k = int(peak_rows[j])
        peak, estimate = float(peaks[j]), float(limit.value or np.inf)
        out.append(f"{label}: {limit.joint_name} peaks at {np.degrees(peak):.1f}{unit} at t = {k * period:.3f} s, "
                   f"{100 * peak / estimate:.0f} % of its estimated limit {np.degrees(estimate):.1f}{unit} "
                   f"({limit.source}): a warning, not a refusal; {limit.reason}")
    return out


def payload_of(program: ProgramFile) -> PayloadParams:
    """The payload a program carries: its own, else its header's ``payload`` field, else the default."""
    if program.payload is not None:
        return program.payload
    stated = program.metadata.get("payload") if isinstance(program.metadata, dict) else None
    if isinstance(stated, dict):
        from pipeline.paramtypes import validate

        return validate(PayloadParams, {"mass": stated.get("mass_kg"), "center_of_mass": stated.get("center_of_mass_m"),
                                        "inertia": stated.get("inertia_kg_m2")}, "payload")
    return PayloadParams()


def finite_program(program: ProgramFile) -> ProgramFile:
    """``program`` if everything the checks compute with is finite and shaped as they expect; a one-line
    InputError otherwise (issue 21, H1: a NaN compares False with every limit and would pass them all)."""
    from pipeline.errors import InputError
    from pipeline.storage.numbers import first_bad_row

    where = f"{program.format} program"
    if not (np.isfinite(program.period) and 1e-4 <= program.period <= 1.0):
        raise InputError(f"{where}: period {program.period!r} s is not a controller period (0.1 ms … 1 s)")
    q = np.asarray(program.q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 6 or q.shape[0] < 2:
        raise InputError(f"{where}: expected at least two rows of 6 joint values, got shape {q.shape}")
    bad = None if np.isfinite(q).all() else first_bad_row(q, np.inf)  # (the common case in one pass)
    if bad is not None:
        raise InputError(f"{where}: point {bad[0] + 1}, joint {bad[1] + 1}: {float(q[bad])!r} is not a finite angle")
    home = np.asarray(program.home, dtype=float)
    if home.shape != (6,) or not np.all(np.isfinite(home)):
        raise InputError(f"{where}: the stated home {home.tolist()} is not six finite angles")
    if program.t is not None:
        t = np.asarray(program.t, dtype=float)
        if t.shape != (q.shape[0],) or not np.all(np.isfinite(t)):
            k = int(np.flatnonzero(~np.isfinite(t))[0]) + 1 if t.shape == (q.shape[0],) else 0
            raise InputError(f"{where}: point {k}: the time stamps are not one finite value per point")
    if not (np.isfinite(program.quantum) and 0.0 <= program.quantum < 0.01):
        raise InputError(f"{where}: the stated resolution {program.quantum!r} rad is not a resolution")
    return program


def check_file(program: ProgramFile, strict_limits: bool = False) -> CheckResult:
    """:func:`check_program` on a program read back from a file (after :func:`finite_program`)."""
    program = finite_program(program)
    return check_program(program.q, program.period, program.robot, program.home, program.quantum, program.t,
                         payload_of(program), strict_limits)
