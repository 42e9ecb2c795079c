"""The workbench's "Tune" view: scenario and mode, preview window, washout filters, CLIK gains, the rig, the
virtual sensor, room to move, "Reset to defaults…", CSV upload.

Every control is a :class:`~app.panels.Binding` on one path of the shell's parameter dictionary. A callback
only stores the new value there (in SI units) and asks the shell to recompute (:meth:`Shell.request`); a value
outside its range (the Kp/Ko range follows the controller period) is refused in words naming the label, not
clamped, and kept in ``shell.refused`` until it is fixed. Uses only :class:`app.shell_api.Shell`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import html
import tempfile
from pathlib import Path
from typing import Any

import viser

from app import panels, rig_panel, security, uploads
from app.messages import grey, screen_text
from app.number_field import NumberField, format_number
from app.panels import APPLY_HINT, Binding
from app.preview import PreviewWindow
from app.room_panel import RoomPanel
from app.sensor_tab import error_model_folder
from app.shell_api import Client, Shell
from pipeline.errors import ParameterError, WorkbenchError
from pipeline.files.params import ParameterSet, params_from_dict
from pipeline.kinematics.robots import robot_names
from pipeline.limits import MAX_UPLOAD_BYTES
from pipeline.scenario.runs import describe_scenarios

DEFAULTS_NOTE = (
    "Defaults pass on every shipped robot in both modes, judged on the rig. On the UR5 and UR10 in gyroscope "
    "mode wrist 2 reaches its estimated acceleration limit (Plots → Joints): a warning, not a failure, because UR "
    "publishes no acceleration limits (the estimate is velocity limit × 1 s⁻¹); the exported robot program is "
    "checked against it all the same."
)


def get_path(data: dict[str, Any], path: tuple[Any, ...]) -> Any:
    """The value at ``path`` of the nested parameter dictionary (an int element indexes a list)."""
    for key in path:
        data = data[key]
    return data


def set_path(data: dict[str, Any], path: tuple[Any, ...], value: Any) -> None:
    """Store ``value`` at ``path`` of the nested parameter dictionary."""
    for key in path[:-1]:
        data = data[key]
    data[path[-1]] = value


def shown(value: Any) -> str:
    """A control's value as a message shows it (numbers as the box shows them)."""
    return format_number(value) if isinstance(value, float) else str(value)


class TuneView:
    """The "Tune" tab (built inside the caller's ``with tabs.add_tab(...)``)."""

    def __init__(self, shell: Shell) -> None:
        self.shell = shell
        gui = shell.server.gui
        state = shell.state
        self.scenario_paths: dict[str, str] = {}  # dropdown label → CSV path of uploaded scenarios
        names = tuple(name for name, _ in describe_scenarios())
        current = state["scenario"]["name"]
        options = names if current in names else (*names, current)
        setup, self.upload = panels.setup_panel(gui, state, options, robot_names(), shell.folders)
        with shell.folders["setup"]:  # an upload's refusal, in words right under the upload button
            self.upload_md = gui.add_markdown("", order=self.upload.order + 0.0001, visible=False)
        self._build_preview_folder()
        bindings = setup + panels.washout_panel(gui, state["accel_washout"], shell.folders)
        bindings += panels.clik_panel(gui, state["clik"], shell.folders)
        self.rig_panel = rig_panel.rig_panel(gui, state)
        bindings += self.rig_panel.bindings
        self.error_model_panel = error_model_folder(shell, gui)  # Virtual sensor (sim_* output), issue 11
        bindings += self.error_model_panel.bindings
        self.room_panel = RoomPanel(shell, gui, setup)  # sensor mounting, fit neutral pose (issue 13)
        bindings += self.room_panel.bindings
        self.defaults_md = gui.add_markdown(grey(DEFAULTS_NOTE))
        reset = gui.add_button("Reset to defaults…", icon=viser.Icon.RESTORE,
                               hint="filters and CLIK back to their defaults; scenario, mode and robot stay")
        reset.on_click(lambda event: self.confirm_reset(event.client))
        self.upload.on_upload(lambda event: self.use_csv(*uploads.take_upload(self.upload), event.client))
        for binding in bindings:
            binding.handle.on_update(lambda event, b=binding: self.on_control(b, event.client))
        self.bindings: list[Binding] = bindings
        for binding in bindings:
            shell.guard.remember(binding.handle)

    def _build_preview_folder(self) -> None:
        gui = self.shell.server.gui
        with gui.add_folder("Preview window (long recordings)", expand_by_default=False):
            gui.add_markdown(grey("Compute only a window of the run for live tuning; the filters start at rest "
                                  "at the window start. Turn it off to judge and export the whole run."))
            self.preview_on = gui.add_checkbox("preview a window", False)
            self.preview_start = NumberField(gui, "window start (s)", 0.0, hint=f"0 s or more; {APPLY_HINT}")
            self.preview_length = NumberField(gui, "window length (s)", 60.0, hint=f"more than 0 s; {APPLY_HINT}")
            self.resample_csv = gui.add_checkbox("resample a non-uniform CSV",
                                                 bool(self.shell.state["scenario"]["resample"]),
                                                 hint="interpolate a CSV whose time steps vary onto its median step")
        for handle in (self.preview_on, self.preview_start, self.preview_length):
            handle.on_update(lambda event: self.on_preview(event.client))
        self.resample_csv.on_update(lambda event: self.on_resample(event.client))

    # --------------------------------------------------------------------------------------- state changes

    def on_control(self, binding: Binding, client: Client) -> None:
        shell = self.shell
        if shell.syncing:
            return
        with shell.lock:
            shell.guard.restore(binding.handle)  # options/range as the server set them, whatever a client sent
            problem = shell.guard.problem(binding.handle)
            if problem is not None:  # a client sent a value the control cannot hold: put it back for everyone
                self.sync_controls()
                shell.notify("Value refused", problem, "red", client)
                return
            value = binding.handle.value
            before = binding.to_ui(get_path(shell.state, binding.path))
            if binding.path not in shell.refused and value == before:
                return  # unchanged (e.g. a control another refusal restored)
            refusal = binding.refusal(value, shell.state)
            if refusal is not None:
                shell.refused[binding.path] = refusal
            else:
                shell.refused.pop(binding.path, None)
                if binding.path == ("scenario", "name"):
                    value = self.scenario_paths.get(value, value)
                set_path(shell.state, binding.path, binding.from_ui(value))
                if binding.describe is not None:
                    binding.handle.label = binding.describe(get_path(shell.state, binding.path))
                shell.announce(f"{binding.label or binding.handle.label} {shown(before)} → {shown(value)}", client)
            self.recheck_dependent()
            self.update_visibility()
            self.show_refusals()
            shell.request(client)  # with a refusal standing: shows it, computes nothing

    def show_refusals(self) -> None:
        """Each typed field shows its own refusal under the box (server-wide: every browser sees it)."""
        refused = self.shell.refused
        for binding in self.bindings:
            if isinstance(binding.handle, NumberField):
                binding.handle.show_refusal(refused.get(binding.path))
        for field in (self.preview_start, self.preview_length):
            field.show_refusal(refused.get(("preview",)))

    def recheck_dependent(self) -> None:
        """Re-check controls whose range follows other parameters (Kp/Ko follow the period): apply a refused
        value that became valid, refuse a stored value that no longer is."""
        shell = self.shell
        for binding in self.bindings:
            if binding.why is None and binding.path not in shell.refused:
                continue
            refusal = binding.refusal(binding.handle.value, shell.state)
            if refusal is not None:
                shell.refused[binding.path] = refusal
            elif binding.path in shell.refused:
                del shell.refused[binding.path]
                set_path(shell.state, binding.path, binding.from_ui(binding.handle.value))
            if binding.path == ("clik", "position_gain") or binding.path == ("clik", "orientation_gain"):
                binding.handle.hint = panels.gain_hint(shell.state)

    def sync_controls(self) -> None:
        """Mirror the shell's state onto every control (their callbacks store nothing)."""
        shell = self.shell
        with shell.quiet():
            for binding in self.bindings:
                value = get_path(shell.state, binding.path)
                if binding.path == ("scenario", "name") and value not in binding.handle.options:
                    binding.handle.value = self.add_scenario_option(str(value))
                    continue
                if binding.path == ("scenario", "name"):
                    binding.handle.value = next((k for k, v in self.scenario_paths.items() if v == value), value)
                    continue
                binding.handle.value = binding.to_ui(value)
                if binding.describe is not None:
                    binding.handle.label = binding.describe(value)
            self.resample_csv.value = bool(shell.state["scenario"]["resample"])
            self.show_refusals()
            for binding in self.bindings:
                if binding.why is not None:
                    binding.handle.hint = panels.gain_hint(shell.state)

    def update_visibility(self) -> None:
        """Show only what the current mode, split and CLIK variant use."""
        state = self.shell.state
        accel = state["mode"] == "accel"
        split = state["accel_washout"]["split"]
        manipulability = state["clik"]["variant"] == "manipulability"
        folders = self.shell.folders
        for key in ("translation_x", "translation_y", "translation_z", "drift"):
            folders[key].visible = accel
        for key in ("tilt_x", "tilt_y"):
            folders[key].visible = accel and split == "classical"
        folders["gyro"].visible = not accel
        visible = {
            ("accel_washout", "tilt_rolloff"): split == "complementary",
            ("clik", "null_space_gain"): manipulability,
            ("clik", "yaw_return_gain"): manipulability and accel,
            ("clik", "position_return_gain"): manipulability and not accel,
            ("clik", "drift_speed"): manipulability and not accel,
        }
        for binding in self.bindings:
            if binding.path in visible:
                binding.handle.visible = visible[binding.path]
        self.rig_panel.update(state, self.shell.refused, self.shell.quiet)

    # ------------------------------------------------------------------------------------------ reset

    def confirm_reset(self, client: Client) -> None:
        if client is None:
            self.reset(None)
            return
        with client.gui.add_modal("Reset to defaults?") as modal:
            client.gui.add_markdown("Filters, CLIK gains and limits go back to their defaults. "
                                    "The scenario, the mode and the robot stay as they are.")
            yes = client.gui.add_button("Reset", color="red")
            no = client.gui.add_button("Cancel")

        def do(_event: viser.GuiEvent) -> None:
            modal.close()
            self.reset(client)

        yes.on_click(do)
        no.on_click(lambda _event: modal.close())

    def reset(self, client: Client = None) -> None:
        """Every parameter back to its default except the scenario, the mode and the robot."""
        shell = self.shell
        with shell.lock:
            defaults = ParameterSet()
            try:
                current = params_from_dict(shell.state)
            except ParameterError:
                params = dataclasses.replace(defaults, scenario=dataclasses.replace(
                    defaults.scenario, name=shell.state["scenario"]["name"]), mode=shell.state["mode"])
            else:
                params = dataclasses.replace(defaults, scenario=current.scenario, mode=current.mode,
                                             robot=current.robot)
            shell.set_params(params, client)

    # ------------------------------------------------------------------------------- preview and resample

    def window(self) -> PreviewWindow | None:
        """The preview window asked for, None for the whole run."""
        if not self.preview_on.value or ("preview",) in self.shell.refused:
            return None
        return PreviewWindow(float(self.preview_start.value), float(self.preview_length.value))

    def on_preview(self, client: Client) -> None:
        shell = self.shell
        if shell.syncing:
            return
        problem = None
        start, length = self.preview_start.value, self.preview_length.value
        if self.preview_on.value:
            if isinstance(start, str) or isinstance(length, str):
                problem = f"preview window: “{start if isinstance(start, str) else length}” is not a number of seconds"
            elif not float(self.preview_length.value) > 0:
                problem = f"window length {self.preview_length.value:g} s is not positive; type a length > 0 s"
            elif not float(self.preview_start.value) >= 0:
                problem = f"window start {self.preview_start.value:g} s is negative; type 0 s or more"
        if problem is not None:
            shell.refused[("preview",)] = problem
        else:
            shell.refused.pop(("preview",), None)
        self.show_refusals()
        shell.request(client)

    def on_resample(self, client: Client) -> None:
        shell = self.shell
        if shell.syncing:
            return
        with shell.lock:
            shell.state["scenario"]["resample"] = bool(self.resample_csv.value)
            shell.request(client)

    # ------------------------------------------------------------------------------------------ CSV upload

    def add_scenario_option(self, path: str) -> str:
        """The dropdown label of an uploaded scenario file (added to the options once)."""
        label = f"file: {Path(path).name}"
        self.scenario_paths[label] = path
        handle = self.bindings[0].handle
        if label not in handle.options:
            handle.options = (*handle.options, label)
            self.shell.guard.remember(handle)
        return label

    def use_csv(self, filename: str, content: bytes, client: Client = None) -> bool:
        """Check an uploaded CSV; if it loads, store it under sessions/uploads/<digest>/<name>.csv and make it the
        scenario (named after the file). A bad file shows the InputError (under the upload button, for every
        browser, and in a toast) and leaves the current scenario loaded."""
        return self._use_csv(filename, content, client)

    def _refuse_upload(self, title: str, text: str, client: Client) -> bool:
        words = html.escape(f"{title}: {screen_text(text)}")
        self.upload_md.content = f'<span style="color:#c92a2a">{words}</span>'
        self.upload_md.visible = True
        self.shell.notify(title, text, "red", client)
        return False

    def _use_csv(self, filename: str, content: bytes, client: Client) -> bool:
        from pipeline.scenario.csvio import load_csv
        from pipeline.storage.atomic import atomic_open

        shell = self.shell
        uploads_dir = shell.sessions_dir / "uploads"
        if len(content) > MAX_UPLOAD_BYTES:
            return self._refuse_upload("CSV not loaded", f"{security.excerpt(filename)}: larger than "
                                       f"{MAX_UPLOAD_BYTES:,} bytes (the upload limit); a file this large runs from "
                                       "the command line", client)
        quota = uploads.quota_problem(shell.sessions_dir, len(content))
        if quota is not None:
            return self._refuse_upload("CSV not stored", quota, client)
        resample = bool(shell.state["scenario"]["resample"])
        stem = uploads.stored_stem(filename, "upload")  # "€.csv", "..": a sane name, not UnboundLocalError (L1)
        try:
            with tempfile.TemporaryDirectory() as tmp:
                probe = Path(tmp) / f"{stem}.csv"
                probe.write_bytes(content)
                scenario = load_csv(probe, resample=resample)
        except WorkbenchError as exc:
            text = str(exc).replace(f"{stem}.csv", filename)
            if "resample" in text:
                text += " — or tick “resample a non-uniform CSV” (Tune → Preview window) and upload again"
            return self._refuse_upload("CSV received, not used", text, client)
        # a folder per content digest: a re-upload under the same name is a new scenario, never a stale cache
        # hit, and the scenario keeps the file's own name
        target = uploads_dir / hashlib.sha256(content).hexdigest()[:12] / f"{stem}.csv"
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            with atomic_open(target, "wb", encoding=None) as handle:
                handle.write(content)
        except OSError as exc:
            return self._refuse_upload("CSV not stored", f"{target.name}: {exc.strerror or exc}; check the server's "
                                       "sessions folder", client)
        with shell.lock:
            shell.state["scenario"]["name"] = str(target)
            with shell.quiet():
                self.bindings[0].handle.value = self.add_scenario_option(str(target))
            notes = list(scenario.info.get("warnings", []))
            body = f"{scenario.n} samples at {scenario.sample_rate:g} Hz, {scenario.duration:g} s"
            if notes:
                body += " — " + "; ".join(notes)
            self.upload_md.visible = False
            shell.notify(f"Scenario {stem}", body, "yellow" if notes else "green", client)
            return shell.request(client)
