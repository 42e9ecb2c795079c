"""What a run writes: joints.csv, imu.csv, report.json (all atomic, never NaN)."""

from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from . import __version__
from .fileio import atomic_write_text
from .params import params_to_dict
from .robots import urdf_reference
from .runner import Result

IMU_COLUMNS = (
    "t",
    *(f"ref_{c}" for c in ("fx", "fy", "fz", "wx", "wy", "wz")),
    *(f"rep_{c}" for c in ("fx", "fy", "fz", "wx", "wy", "wz")),
)


def _csv_text(header: list[str], columns: list[np.ndarray], fmt: str = "%.10g") -> str:
    table = np.column_stack(columns)
    if not np.all(np.isfinite(table)):
        raise ValueError("refusing to write non-finite values")  # the pipeline must never produce them
    buffer = io.StringIO()
    buffer.write(",".join(header) + "\n")
    np.savetxt(buffer, table, delimiter=",", fmt=fmt)
    return buffer.getvalue()


def joints_csv(result: Result) -> str:
    """``t`` then ``q_<joint>`` and ``dq_<joint>`` for every joint, at the controller rate (rad, rad/s).

    Full double precision: the IMU is recomputed from second differences of q, which amplify rounding by 1/T².
    """
    names = result.robot.joint_names
    header = ["t", *(f"q_{n}" for n in names), *(f"dq_{n}" for n in names)]
    return _csv_text(header, [result.clik.t, result.clik.q, result.clik.dq], fmt="%.17g")


def imu_csv(result: Result) -> str:
    """Reference (R) and reproduced (S) specific force and angular rate on the controller grid."""
    return _csv_text(list(IMU_COLUMNS), [result.clik.t, result.reference, result.reproduced])


def _finite(value: Any) -> Any:
    """JSON has no NaN/inf: replace them with None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def report_dict(result: Result) -> dict[str, Any]:
    """The verdict, the metrics, the full parameter set, and what is needed to recompute the IMU."""
    spec = result.robot.spec
    return _finite(
        {
            "software": {"name": "washout-workbench", "version": __version__},
            "verdict": result.metrics.to_dict()["verdict"],
            "metrics": result.metrics.to_dict(),
            "params": params_to_dict(result.params),
            "scenario": {
                "name": result.scenario.name,
                "digest": result.scenario.digest(),
                "sample_rate": result.scenario.sample_rate,
                "duration": result.scenario.duration,
                "samples": result.scenario.n,
            },
            "robot": {
                "name": spec.name,
                "urdf": urdf_reference(spec),
                "flange_frame": spec.flange_frame,
                "sensor_mount_xyz": result.robot.sensor_mount.translation.tolist(),
                "sensor_mount_rpy": pin.rpy.matrixToRpy(result.robot.sensor_mount.rotation).tolist(),
                "joint_names": list(result.robot.joint_names),
            },
            "imu_recompute": (
                "q from joints.csv; q̇, q̈ by central differences at clik.period; sensor frame = flange_frame ∘ "
                "mount(xyz, rpy); f = R^T(a − g), ω = R^T ω^A (eq. 15–16)"
            ),
            "timings_s": result.timings,
        }
    )


def write_outputs(result: Result, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Write joints.csv, imu.csv and report.json into ``out_dir`` (created if needed)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"joints": out / "joints.csv", "imu": out / "imu.csv", "report": out / "report.json"}
    atomic_write_text(paths["joints"], joints_csv(result))
    atomic_write_text(paths["imu"], imu_csv(result))
    atomic_write_text(paths["report"], json.dumps(report_dict(result), indent=2, allow_nan=False) + "\n")
    return paths
