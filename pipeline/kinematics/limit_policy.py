"""One policy for joint limits (issue 24): is this limit hard for this joint, and where does it come from?

Every consumer of a joint limit asks here — the CLIK (:mod:`pipeline.kinematics.clik` and its compiled twin),
the verdict (:func:`pipeline.evaluation.metrics.verdict`), the program checker
(:mod:`pipeline.programs.checker`) and the tuner (:func:`pipeline.campaign.table.constraint_values`):

* **published limits are hard everywhere**: position, speed, joint torque and payload moment, wherever the
  manufacturer gives them — the CLIK holds them, the verdict fails on them, the checker refuses, the tuner
  treats them as hard constraints;
* **estimated limits are warnings by default**: the CLIK does not clip at an estimate (the motion is judged as
  it is), the verdict warns, the checker warns, the tuner reports a soft constraint;
* **strict** (``robot.strict_limits``, ``--strict-limits``, the workbench's "strict limits" box) makes every
  estimate hard in all four at once;
* **one exception, for safety**: a joint with no published torque limit, no published payload moment and no
  published acceleration limit (SMART SiX joints 1–3 today) has nothing published that guards its dynamics, so
  its estimated acceleration limit stays hard *in the program checker* (and so in the tuner, whose best set is
  meant to become a program); the verdict warns and says that the checker will refuse, naming the joint.

Every :class:`JointLimit` carries its ``source`` in the words messages use ("UR: published maximum joint torque",
"estimate, robots/README.md (…)"), from :class:`pipeline.kinematics.robots.RobotSpec`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

if TYPE_CHECKING:  # pinocchio: an export imports it beside the table parse (issue 23)
    from pipeline.kinematics.robots import Robot

LimitKind = Literal["position", "velocity", "acceleration", "torque", "payload_moment"]
KINDS: tuple[LimitKind, ...] = ("position", "velocity", "acceleration", "torque", "payload_moment")
UNITS = {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s²", "torque": "N·m", "payload_moment": "N·m"}

Consumer = Literal["clik", "verdict", "checker", "tuner"]

STRICT_HINT = "--strict-limits makes it hard"


@dataclass(frozen=True)
class JointLimit:
    """One limit of one joint under a policy.

    ``value`` is in SI units (the lower/upper range is in the robot model; ``value`` is then the upper bound) or
    None where nothing is known. ``hard`` applies to the CLIK and the verdict, ``hard_in_program`` to the program
    checker and the tuner; ``reason`` says in one phrase why the limit is (or is not) hard.
    """

    kind: LimitKind
    joint: int  # 0-based
    joint_name: str
    value: float | None
    published: bool
    source: str
    hard: bool
    hard_in_program: bool
    reason: str

    @property
    def label(self) -> str:
        """``joint 5 (wrist_2_joint)``, as the verdict names joints."""
        return f"joint {self.joint + 1} ({self.joint_name})"

    def hard_for(self, consumer: Consumer) -> bool:
        """Whether ``consumer`` treats this limit as hard (clip / fail / refuse / hard constraint)."""
        return self.hard_in_program if consumer in ("checker", "tuner") else self.hard

    def to_dict(self) -> dict[str, Any]:
        return {"value": self.value, "unit": UNITS[self.kind], "published": self.published, "source": self.source,
                "hard": self.hard, "hard_in_program": self.hard_in_program, "reason": self.reason}


@dataclass(frozen=True)
class LimitPolicy:
    """The limits of one robot, every kind × joint, under one setting of ``strict``."""

    robot: str
    title: str
    strict: bool
    joint_names: tuple[str, ...]
    limits: tuple[JointLimit, ...]  # KINDS order, then joint order

    def limit(self, kind: LimitKind, joint: int) -> JointLimit:
        return self.limits[KINDS.index(kind) * len(self.joint_names) + joint]

    def of_kind(self, kind: LimitKind) -> tuple[JointLimit, ...]:
        start = KINDS.index(kind) * len(self.joint_names)
        return self.limits[start : start + len(self.joint_names)]

    def hard_mask(self, kind: LimitKind, consumer: Consumer) -> np.ndarray:
        """(n,) bool: which joints ``consumer`` holds to ``kind``."""
        return np.array([limit.hard_for(consumer) for limit in self.of_kind(kind)])

    def clik_acceleration_limits(self, a_max: Sequence[float] | np.ndarray) -> np.ndarray:
        """The acceleration limits the CLIK clips at: ``a_max`` where hard, +inf where the limit is an estimate
        and the policy is not strict (the CLIK then reproduces the motion unclipped and the verdict judges it)."""
        return np.where(self.hard_mask("acceleration", "clik"), np.asarray(a_max, dtype=float), np.inf)

    def summary(self) -> str:
        """One line for the verdict's ``limit_source``: the policy and every source."""
        mode = "strict limits: every estimate is hard, like the published limits" if self.strict else (
            "published limits fail; estimates (not published by the manufacturer) warn, --strict-limits makes "
            "them hard")
        sources = "; ".join(f"{kind.replace('_', ' ')}: {self._sources(kind)}" for kind in KINDS)
        unguarded = [limit.label for limit in self.of_kind("acceleration")
                     if limit.hard_in_program and not limit.hard]
        extra = (f"; the program checker holds the acceleration estimate of {', '.join(unguarded)} hard (nothing "
                 "published guards their dynamics)") if unguarded else ""
        return f"{self.title} — {mode}; {sources}{extra}"

    def _sources(self, kind: LimitKind) -> str:
        return " / ".join(dict.fromkeys(limit.source for limit in self.of_kind(kind)))

    def to_dict(self) -> dict[str, Any]:
        """For report.json: the policy and, per kind, each joint's limit and source."""
        return {"strict": self.strict,
                "limits": {kind: {limit.joint_name: limit.to_dict() for limit in self.of_kind(kind)} for kind in KINDS}}


def _unguarded(spec: Any, joint: int) -> bool:
    """No published torque, payload moment or acceleration limit guards this joint's dynamics."""
    return (spec.torque_limits[joint] is None and spec.payload_moment_limits[joint] is None
            and not spec.acceleration_limits_published)


def limit_policy(robot: Robot, strict: bool = False) -> LimitPolicy:
    """The :class:`LimitPolicy` of ``robot``: the one place that says which of its limits is hard and why."""
    spec = robot.spec
    names = tuple(robot.joint_names)
    limits: list[JointLimit] = []

    def add(kind: LimitKind, j: int, value: float | None, published: bool, source: str) -> None:
        if value is None:  # nothing to hold the joint to
            hard = hard_in_program = False
            reason = "not published and not estimated: only reported"
        elif published:
            hard = hard_in_program = True
            reason = "published: hard"
        elif strict:
            hard = hard_in_program = True
            reason = "hard under strict limits"
        elif kind == "acceleration" and _unguarded(spec, j):
            hard, hard_in_program = False, True
            reason = (f"the program checker refuses it: joint {j + 1} ({names[j]}) has no published torque, "
                      "payload-moment or acceleration limit, so this estimate is the only guard of its dynamics")
        else:
            hard = hard_in_program = False
            reason = STRICT_HINT
        limits.append(JointLimit(kind, j, names[j], value, published, source, hard, hard_in_program, reason))

    for j in range(len(names)):
        add("position", j, float(robot.q_max[j]), True, spec.position_limit_source)
    for j in range(len(names)):
        add("velocity", j, float(robot.v_max[j]), True, spec.velocity_limit_source)
    for j in range(len(names)):
        add("acceleration", j, float(robot.a_max[j]), spec.acceleration_limits_published,
            spec.acceleration_limit_source)
    for j in range(len(names)):
        torque = spec.torque_limits[j]
        add("torque", j, None if torque is None else float(torque), torque is not None, spec.torque_limit_source)
    for j in range(len(names)):
        moment = spec.payload_moment_limits[j]
        add("payload_moment", j, None if moment is None else float(moment), moment is not None,
            spec.payload_moment_limit_source)
    return LimitPolicy(spec.name, spec.title, bool(strict), names, tuple(limits))
