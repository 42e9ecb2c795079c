"""What a run writes: joints.csv, imu.csv, report.json (all atomic, never NaN)."""

from __future__ import annotations

import contextlib
import io
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np
import pinocchio as pin

from pipeline import __version__
from pipeline.files.odometry_export import add_odometry, odometry_table
from pipeline.files.params import params_to_dict
from pipeline.kinematics.limit_policy import limit_policy
from pipeline.kinematics.robots import urdf_reference
from pipeline.memory import release_free_memory
from pipeline.runner import Result
from pipeline.storage.atomic import atomic_folder, atomic_open
from pipeline.storage.csvwrite import write_csv
from pipeline.storage.jsonsafe import json_safe
from pipeline.storage.manifest import manifest_of
from pipeline.storage.outlock import folder_lock

IMU_COLUMNS = (
    "t",
    *(f"ref_{c}" for c in ("fx", "fy", "fz", "wx", "wy", "wz")),
    *(f"rep_{c}" for c in ("fx", "fy", "fz", "wx", "wy", "wz")),
    *(f"rig_{c}" for c in ("fx", "fy", "fz", "wx", "wy", "wz")),  # predicted on the rig (pipeline/rig)
)
SIM_COLUMNS = tuple(f"sim_{c}" for c in ("fx", "fy", "fz", "wx", "wy", "wz"))
"""Virtual sensor output (params.sensor on): what the modelled sensor would read, in its own axes."""

TABLE_FORMATS = ("csv", "parquet")
RUN_FILES = ("joints.csv", "imu.csv", "joints.parquet", "imu.parquet", "odometry.csv", "report.json")
"""What write_outputs owns in a run folder: an old one it does not write this time is dropped, not carried over."""
PARALLEL_ROWS = 200_000
"""From this many rows (400 s at 2 ms) joints.csv and imu.csv are written in parallel threads."""


def _write_csv(
    handle: IO[bytes],
    header: list[str],
    columns: list[np.ndarray],
    significant: int | None,
    progress: Callable[[float], None] | None = None,
) -> None:
    """Header, then rows in blocks (pipeline/storage/csvwrite.py: no full copy of the table, as text or numbers)."""
    write_csv(handle, header, columns, significant, progress)


def _csv_text(header: list[str], columns: list[np.ndarray], significant: int | None) -> str:
    buffer = io.BytesIO()
    _write_csv(buffer, header, columns, significant)
    return buffer.getvalue().decode("ascii")


def _joints_table(result: Result) -> tuple[list[str], list[np.ndarray], int | None]:
    """``t`` then ``q_<joint>`` and ``dq_<joint>`` for every joint, at the controller rate (rad, rad/s), then
    ``cmd_<joint>`` (the command sent to the robot: ``q`` pre-compensated for the rig model, or ``q`` itself) and
    ``qa_<joint>`` (the predicted actual joint angles on the rig).

    Full double precision (shortest round-trip decimals): the IMU is recomputed from second differences of q,
    which amplify rounding by 1/T².
    """
    names = result.robot.joint_names
    header = ["t", *(f"q_{n}" for n in names), *(f"dq_{n}" for n in names)]
    columns = [result.clik.t, result.clik.q, result.clik.dq]
    if result.rig is not None:
        header += [*(f"cmd_{n}" for n in names), *(f"qa_{n}" for n in names)]
        columns += [result.rig.command, result.rig.actual]
    return header, columns, None


def _imu_table(result: Result) -> tuple[list[str], list[np.ndarray], int | None]:
    """Reference (R) and reproduced (S) specific force and angular rate on the controller grid (10 significant
    digits, the values ``%.10g`` gives)."""
    columns = [result.clik.t, result.reference, result.imu.specific_force, result.imu.angular_rate]
    header = list(IMU_COLUMNS[:13])
    if result.rig is not None:
        header = list(IMU_COLUMNS)
        columns += [result.rig.imu.specific_force, result.rig.imu.angular_rate]
    if result.sensor is not None:
        header += list(SIM_COLUMNS)
        columns.append(result.sensor)
    return header, columns, 10


def joints_csv(result: Result) -> str:
    """joints.csv as text (for browser downloads)."""
    return _csv_text(*_joints_table(result))


def imu_csv(result: Result) -> str:
    """imu.csv as text (for browser downloads)."""
    return _csv_text(*_imu_table(result))


def report_dict(result: Result) -> dict[str, Any]:
    """The verdict, the metrics, the full parameter set, and what is needed to recompute the IMU."""
    spec = result.robot.spec
    return json_safe(
        {
            "software": {"name": "washout-workbench", "version": __version__},
            "verdict": result.metrics.to_dict()["verdict"],
            "metrics": result.metrics.to_dict(),
            "params": params_to_dict(result.params),
            "scenario": {
                "name": result.scenario.name,
                "digest": result.scenario.digest(),
                "sample_rate": result.scenario.info.get("resampled", {}).get("from_hz", result.scenario.sample_rate),
                "analysis_rate": result.scenario.sample_rate,  # the controller grid the run was judged on
                "duration": result.scenario.duration,
                "samples": result.scenario.n,
            },
            "robot": {
                "name": spec.name,
                "urdf": urdf_reference(spec),
                "urdf_path": str(spec.urdf_path.resolve()),  # absolute: what a user's tools open
                "flange_frame": spec.flange_frame,
                "sensor_mount_xyz": result.robot.sensor_mount.translation.tolist(),
                "sensor_mount_rpy": pin.rpy.matrixToRpy(result.robot.sensor_mount.rotation).tolist(),
                "joint_names": list(result.robot.joint_names),
                "neutral_q": [float(v) for v in result.robot.neutral_q],  # rad, the pose the run started from
                # issue 24: every joint limit with its value, source and whether it was hard in this run
                "limits": limit_policy(result.robot, result.params.robot.strict_limits).to_dict(),
            },
            "room_to_move": None if getattr(result, "room", None) is None else result.room.to_dict(),
            "imu_recompute": (
                "q from joints.csv; q̇, q̈ by central differences of q at clik.period (the dq_ columns are the "
                "commanded velocities (q_{k+1} − q_k)/T, not these); sensor frame = flange_frame ∘ mount(xyz, rpy); "
                "f = R^T(a − g), ω = R^T ω^A (eq. 15–16)"
            ),
            "timings_s": result.timings,
            **_rig_section(result),
        }
    )


def _rig_section(result: Result) -> dict[str, Any]:
    """report.json's rig entries: the model, latency, torques, on-rig and ideal metrics (pipeline/rig)."""
    if result.rig is None:
        return {}
    from pipeline.rig.basis import predicted_basis

    rig = result.rig.to_dict()
    return {
        "ideal_verdict": rig["ideal_verdict"],  # "verdict" above is the one judged on the rig
        "verdict_basis": predicted_basis(rig) if result.rig.model is not None else {"basis": "ideal"},
        "rig": rig,
        "rig_recompute": (
            "the qa_ columns of joints.csv through the same recipe as q give the rig_ columns of imu.csv; cmd_ is "
            "what is sent to the robot (joint limits are checked on it); torques by pinocchio.rnea on qa with the "
            "payload (params.rig.payload, in S) added to the last joint's body"
        ),
    }


def write_outputs(
    result: Result, out_dir: str | os.PathLike[str], progress: Callable[[str, float], None] | None = None,
    table_format: str = "csv",
) -> dict[str, Path]:
    """Write joints.csv, imu.csv and report.json into ``out_dir`` (created if needed); ``table_format="parquet"``
    writes joints.parquet and imu.parquet instead (same columns and values; report.json's ``files`` names them).

    All three are written into a staging folder beside ``out_dir`` that replaces it in one rename once every one
    is complete (:func:`~pipeline.storage.atomic.atomic_folder`), so a failure (or a kill) while writing leaves the
    previous set untouched, never a new joints.csv beside an old report.
    ``progress(label, fraction)`` is called as the CSV files are written (they dominate on hour-long runs).
    """
    if table_format not in TABLE_FORMATS:
        raise ValueError(f"table_format must be one of {TABLE_FORMATS}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    suffix = f".{table_format}"
    paths = {"joints": out / f"joints{suffix}", "imu": out / f"imu{suffix}", "report": out / "report.json"}
    report = report_dict(result)
    odometry = add_odometry(result, out, paths, report)  # issue 20: odometry.csv and report["odometry"]
    report["files"] = {key: str(path.resolve()) for key, path in paths.items()}  # absolute: resolvable by a user
    with contextlib.ExitStack() as renames:  # the folder is swapped in whole on exit, or left as it was on an error
        renames.enter_context(folder_lock(out))  # entered first, released last: after the swap
        stage = renames.enter_context(atomic_folder(out, owned=RUN_FILES))  # issue 21, H2: one rename
        staged = {key: stage / path.name for key, path in paths.items()}
        if odometry is not None:  # first, and the truth dropped: it is not held while the large tables are written
            with open(staged["odometry"], "wb") as handle:
                _write_csv(handle, *odometry_table(odometry))
            odometry = None
        if result.clik.t.shape[0] >= PARALLEL_ROWS:  # the truth's temporaries (an hour-long run: 0.2 GB)
            release_free_memory()
        handles = {key: renames.enter_context(open(staged[key], "wb")) for key in ("joints", "imu")}
        from pipeline.storage.parquetwrite import write_parquet

        _write_tables(result, handles, progress, write_parquet if table_format == "parquet" else _write_csv)
        for handle in handles.values():
            handle.close()  # complete on disk before the manifest hashes them (closing twice is harmless)
        tables = [staged[key] for key in ("joints", "imu", "odometry") if key in staged]
        report["manifest"] = manifest_of(stage, [path.name for path in tables])  # what belongs to this report
        report_text = json.dumps(report, indent=2, allow_nan=False) + "\n"
        renames.enter_context(atomic_open(staged["report"])).write(report_text)
    return paths


def _write_tables(
    result: Result, handles: dict[str, IO[bytes]], progress: Callable[[str, float], None] | None,
    writer: Callable[..., None],
) -> None:
    """joints.csv and imu.csv; long tables side by side in two threads (pyarrow formats without the GIL: on two
    cores the pair takes the time of the larger one), short ones in this thread."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    lock = threading.Lock()
    tables = (("joints", _joints_table), ("imu", _imu_table))

    def write(key: str, table: Callable[[Result], tuple[list[str], list[np.ndarray], int | None]]) -> None:
        label = f"writing {key}"

        def report(fraction: float) -> None:
            if progress is not None:
                with lock:
                    progress(label, fraction)

        writer(handles[key], *table(result), progress=report)

    if result.clik.t.shape[0] < PARALLEL_ROWS:
        for key, table in tables:
            write(key, table)
        return
    with ThreadPoolExecutor(max_workers=2) as pool:
        for future in [pool.submit(write, key, table) for key, table in tables]:
            future.result()
