"""The workbench's "Rig loop" tab (issue 18, item 5): learn the command from what the arm did.

1. "Start from the run on screen" writes the current result as a run folder (``workbench run``'s files) under
   ``sessions/rig-loop/<stamp>/it0`` — the run whose program the arm plays (Robot tab → Export to robot);
2. upload the joint log the arm recorded (``t,q_<joint>`` CSV, our UR replay record, a ur_rtde recording or a
   C4G Open log; a rosbag2 folder cannot be uploaded: use ``workbench iterate``), optionally the log's offset;
   optionally a trusted reference IMU's recording (the sensor test's formats), whose error is learned instead of
   the encoders' above 0.1 Hz (``workbench iterate --imu``, :mod:`pipeline.rig.learning.imu_error`);
3. "Iterate" runs :func:`pipeline.rig.learning.iterate.iterate` (off the GUI thread) into ``it<k+1>``: the
   iteration table, the verdict on ``meas_*`` and the overlay ``meas_*`` against the reference;
4. "Build the next program" downloads the program of the latest folder (the same build and checker as
   ``workbench program --run``).

The view uses only :class:`app.shell_api.Shell`; it holds no parameter of the washout run.
"""

from __future__ import annotations

import hashlib
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from app import panels, plots, uploads
from app.units import UnitChoice
from pipeline.errors import ParameterError, WorkbenchError
from pipeline.evaluation.metrics import CHANNELS
from pipeline.limits import MAX_UPLOAD_BYTES
from pipeline.rig.learning.table import iteration_table

if TYPE_CHECKING:
    from app.shell_api import Shell

FORMATS = ("auto", "csv", "rtde", "c4g")
PROGRAM_FORMATS = ("c4g", "ur", "ros2", "rosbag2")
SUFFIXES = (".csv", ".txt", ".log")
OVERLAY_CHANNELS = ("fx", "fy", "wx", "wy", "wz")
"""The channels of the measured-against-reference overlay (fz is not judged in either mode)."""


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def _size(content: bytes) -> str:
    """An upload's size in the unit that shows its digits: kB below 0.1 MB."""
    return f"{len(content) / 1e6:.2f} MB" if len(content) >= 100_000 else f"{len(content) / 1e3:.1f} kB"


def add_tab(app: Shell, tabs: Any) -> RigLoopView:
    """The "Rig loop" tab; the one call the shell makes where it builds the tabs."""
    with tabs.add_tab("Rig loop", viser.Icon.REPEAT):
        return RigLoopView(app)


class RigLoopView:
    """Start folder, log upload, iterate (on a thread), iteration table, overlay, next program."""

    def __init__(self, app: Shell) -> None:
        self.app = app
        self.folders: list[Path] = []  # it0, it1, … of the current loop
        self.log_path: Path | None = None
        self.log_name = ""
        self.imu_path: Path | None = None  # a reference IMU's recording, learned from instead of the encoders
        self.imu_name = ""
        self.error: str | None = None
        self.report: dict | None = None
        self._done = threading.Event()
        self._done.set()
        gui = app.server.gui
        with gui.add_folder("Rig loop: learn from the measured run"):
            gui.add_markdown("<small>Play the program on the arm (or rehearse on the simulated digital twin: README, "
                             "“Digital twin”), record its joints, upload the log, iterate; play the next program; "
                             "repeat until the verdict on the measured IMU passes.</small>")
            self.start_button = gui.add_button("Start from the run on screen", icon=viser.Icon.FOLDER,
                                               hint="write the current result as the loop's first run folder")
            self.upload = gui.add_upload_button("Upload the measured joint log", icon=viser.Icon.UPLOAD,
                                                mime_type="*/*", disabled=True,
                                                hint=f"t,q_<joint> CSV, ur_rtde recording or C4G log; at most "
                                                     f"{MAX_UPLOAD_BYTES // (1024 * 1024)} MB")
            self.format = gui.add_dropdown("log format", FORMATS, initial_value="auto",
                                           hint="auto: recognised from the file")
            self.imu_upload = gui.add_upload_button(
                "Upload a reference IMU recording (optional)", icon=viser.Icon.UPLOAD, mime_type="*/*", disabled=True,
                hint="a trusted IMU on the flange, in a sensor-test format: its error is learned instead of the "
                     "encoders' above 0.1 Hz (it sees flange compliance and backlash, which they cannot)")
            self.imu_md = gui.add_markdown("")
            self.imu_forget = gui.add_button("Learn from the encoders only", icon=viser.Icon.X, visible=False,
                                             hint="forget the uploaded IMU recording")
            self.offset = gui.add_text("log offset (s)", "", hint="log time − run time when known (a log on "
                                       "the run's clock: 0); empty: estimated by cross-correlation")
            self.iterate_button = gui.add_button("Iterate", icon=viser.Icon.PLAYER_PLAY, disabled=True,
                                                 hint="align, learn the next command, check it, write it")
            self.status_md = gui.add_markdown("")
            self.program_format = gui.add_dropdown("program format", PROGRAM_FORMATS, initial_value="c4g")
            self.program_button = gui.add_button("Build the next program", icon=viser.Icon.DOWNLOAD, disabled=True,
                                                 hint="the program of the latest iteration's command")
        with gui.add_folder("Iterations"):
            self.table_md = gui.add_markdown("")
        with gui.add_folder("Measured against reference", expand_by_default=False):
            self.overlay = [panels.uplot(gui, name, ("run time (s)", "reference", "measured (meas_*)"), height=180,
                                         x_label="run time (s)", sync="rig-loop") for name in OVERLAY_CHANNELS]
        self._overlay_result: Any = None  # the iteration the overlay shows (redrawn in another unit choice)
        self._overlay_axes(app.units.choice)
        app.units.on_change(self._units_changed)
        for handle in (self.format, self.program_format):
            app.guard.remember(handle)
        self.start_button.on_click(lambda event: self.start(event.client))
        self.upload.on_upload(lambda event: self.use_log(*uploads.take_upload(self.upload), event.client))
        self.imu_upload.on_upload(lambda event: self.use_imu(*uploads.take_upload(self.imu_upload), event.client))
        self.imu_forget.on_click(lambda _event: self.forget_imu())
        self.iterate_button.on_click(lambda event: self.begin(event.client))
        self.program_button.on_click(lambda event: self.send_program(event.client))

    def _refuse(self, message: str, client: Any) -> None:
        self.error = _one_line(message)
        self.status_md.content = f"**not done:** {self.error}"
        self.app.notify("Rig loop", self.error, "red", client)

    def start(self, client: Any = None) -> bool:
        """Write the result on screen as ``it0`` of a new loop folder."""
        from pipeline.files.export import write_outputs

        try:
            with self.app.lock:
                result = self.app.current_result()
        except ParameterError as exc:
            self._refuse(str(exc), client)
            return False
        if result.rig is None or result.rig.model is None:
            self._refuse("the run on screen has an ideal rig (no model of the arm): choose another rig model in "
                         "Tune → Rig (real robot) first", client)
            return False
        root = self.app.sessions_dir / "rig-loop" / time.strftime("%Y%m%d-%H%M%S")
        try:
            write_outputs(result, root / "it0")
        except OSError as exc:
            self._refuse(f"{root.name}: {exc.strerror or exc}; check the server's sessions folder", client)
            return False
        self.folders = [root / "it0"]
        self.report = None
        self.forget_imu()
        self.upload.disabled = self.imu_upload.disabled = False
        self.program_button.disabled = False
        self.table_md.content = ""
        self.status_md.content = f"loop started in `{root.name}`: export the program (Robot tab), play it, " \
                                 "upload the joint log"
        return True

    def _store(self, filename: str, content: bytes, kind: str, client: Any) -> Path | None:
        """Store an upload next to the loop's folders (sanitised name, atomic write, counted in the uploads'
        quota) → its path, or None after a refusal in words."""
        from pipeline.storage.atomic import atomic_open

        if not self.folders:
            self._refuse("start the loop from the run on screen first", client)
            return None
        if len(content) > MAX_UPLOAD_BYTES:
            self._refuse(f"{filename[:80]}: larger than {MAX_UPLOAD_BYTES:,} bytes (the upload limit); iterate "
                         "on it outside the browser (README, “The rig loop”)", client)
            return None
        quota = uploads.quota_problem(self.app.sessions_dir, len(content))  # counted with the others (issue 21)
        if quota is not None:
            self._refuse(quota, client)
            return None
        stem = uploads.stored_stem(filename, kind)
        suffix = Path(filename).suffix.lower()
        suffix = suffix if suffix in SUFFIXES else ".txt"
        target = self.folders[0].parent / "logs" / hashlib.sha256(content).hexdigest()[:12] / f"{stem}{suffix}"
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            with atomic_open(target, "wb", encoding=None) as handle:
                handle.write(content)
        except OSError as exc:
            self._refuse(f"{target.name}: {exc.strerror or exc}; check the server's sessions folder", client)
            return None
        return target

    def use_log(self, filename: str, content: bytes, client: Any = None) -> bool:
        """Store the uploaded joint log (:meth:`_store`); Iterate is enabled."""
        target = self._store(filename, content, "log", client)
        if target is None:
            return False
        self.log_path, self.log_name = target, target.name
        self.iterate_button.disabled = False
        self.status_md.content = f"log **{self.log_name}** ({_size(content)}): press Iterate"
        return True

    def use_imu(self, filename: str, content: bytes, client: Any = None) -> bool:
        """Store the uploaded reference IMU recording (:meth:`_store`): the next iterations learn from it. Its
        format and clock are read by the iteration (a bad file is refused there, in one line)."""
        target = self._store(filename, content, "imu", client)
        if target is None:
            return False
        self.imu_path, self.imu_name = target, target.name
        self.imu_md.content = (f"<small>learning from the IMU recording **{self.imu_name}** "
                               f"({_size(content)}) above 0.1 Hz, the encoders below</small>")
        self.imu_forget.visible = True
        return True

    def forget_imu(self) -> None:
        """Learn from the encoders only again."""
        self.imu_path, self.imu_name = None, ""
        self.imu_md.content = ""
        self.imu_forget.visible = False

    def _offset(self) -> float | None:
        text = str(self.offset.value).strip()
        if not text:
            return None
        try:
            value = float(text)
        except ValueError:
            raise ParameterError(f"log offset: {text[:20]!r} is not a number of seconds; leave it empty to "
                                 "estimate it") from None
        if not np.isfinite(value) or abs(value) > 86_400:
            raise ParameterError("log offset: give a finite number of seconds within a day")
        return value

    def begin(self, client: Any = None) -> bool:
        """Iterate from the latest folder with the uploaded log, on a thread of its own."""
        if not self._done.is_set():
            return False
        if not self.folders or self.log_path is None:
            self._refuse("start the loop and upload a joint log first", client)
            return False
        try:
            offset = self._offset()
        except ParameterError as exc:
            self._refuse(str(exc), client)
            return False
        self._done.clear()
        self.iterate_button.disabled = True
        self.status_md.content = f"iterating on **{self.log_name}**…"
        args = (self.folders[-1], self.log_path, self.imu_path, str(self.format.value), offset, client)
        threading.Thread(target=self._run, args=args, name="rig-loop", daemon=True).start()
        return True

    def _run(self, folder: Path, log: Path, imu: Path | None, fmt: str, offset: float | None, client: Any) -> None:
        from pipeline.rig.learning.iterate import iterate

        started = time.perf_counter()
        target = folder.parent / f"it{len(self.folders)}"
        try:
            result = iterate(folder, log, target, offset=offset, measured_format=fmt,  # type: ignore[arg-type]
                             imu=imu)
        except WorkbenchError as exc:
            message = str(exc).replace(str(log), self.log_name)
            self._refuse(message if imu is None else message.replace(str(imu), self.imu_name), client)
        except Exception as exc:  # noqa: BLE001 — one line, never a traceback
            self._refuse(f"iteration failed ({type(exc).__name__}): {exc}", client)
        else:
            self.folders.append(target)
            self.report = result.report
            self.error = None
            with self.app.server.atomic():
                self.table_md.content = iteration_table(result.report).markdown()
                self._show_overlay(result)
            learned = "" if imu is None else f", learned from the IMU recording **{self.imu_name}**"
            self.status_md.content = (f"iteration {result.entry['iteration']} written to `{target.name}` in "
                                      f"{time.perf_counter() - started:.1f} s{learned}: build the next program")
        finally:
            self.iterate_button.disabled = False
            self._done.set()

    def wait(self, timeout: float = 120.0) -> bool:
        """Block until no iteration runs (tests, scripts)."""
        return self._done.wait(timeout)

    def _overlay_axes(self, units: UnitChoice) -> None:
        for name, handle in zip(OVERLAY_CHANNELS, self.overlay, strict=True):
            handle.axes = panels.axes_config("run time (s)", f"{name} ({units.channel(name)[0]})")

    def _units_changed(self, units: UnitChoice) -> None:
        with self.app.server.atomic():
            self._overlay_axes(units)
            if self._overlay_result is not None:
                self._show_overlay(self._overlay_result)

    def _show_overlay(self, result: Any) -> None:
        """Reference and measured IMU per judged channel, in the app's unit choice (min/max envelope)."""
        self._overlay_result = result
        units = self.app.units.choice
        for name, handle in zip(OVERLAY_CHANNELS, self.overlay, strict=True):
            index, scale = CHANNELS.index(name), units.channel(name)[1]
            data = plots.minmax_decimate(result.t, [result.reference[:, index] / scale,
                                                    result.measured_imu[:, index] / scale])
            handle.scales = panels.scales_config(plots.y_range(data))
            handle.data = data

    def program(self) -> tuple[str, bytes]:
        """(file name, content) of the program of the latest folder; ProgramRejected/WorkbenchError otherwise."""
        from pipeline.programs.export import program_download
        from pipeline.programs.rundir import load_run

        if not self.folders:
            raise ParameterError("start the loop from the run on screen first")
        fmt = str(self.program_format.value)
        run = load_run(self.folders[-1], with_imu=fmt == "rosbag2", with_speed=fmt == "rosbag2")
        filename, content, _, _ = program_download(run, fmt, None, f"rig-loop_{self.folders[-1].name}")
        return filename, content

    def send_program(self, client: Any = None) -> bool:
        try:
            filename, content = self.program()
        except WorkbenchError as exc:
            self._refuse(str(exc), client)
            return False
        target = client if client is not None else self.app.server
        target.send_file_download(filename, content, save_immediately=True)
        self.status_md.content = f"downloaded **{filename}** (the command of `{self.folders[-1].name}`)"
        return True
