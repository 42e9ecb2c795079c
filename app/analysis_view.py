"""The workbench's "Plots" view: signals reproduced against reference, the filters' and the rig's Bode plots,
the measured gain and coherence, the joints against their limits, the torques.

Plots are updated in place (``.data`` of the existing uPlot handles) when a result arrives
(:meth:`AnalysisView.show`); the plots in a folder no browser shows open (:mod:`app.open_folders`) get their data
only when it is opened (issue 19: the page no longer decodes and draws ~1 MB of hidden charts per change); the
playback cursor is one extra series on the signal plots
(:meth:`AnalysisView.move_cursor`). Uses only :class:`app.shell_api.Shell`.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import viser

from app import panels, plots, rig_panel, rig_plots
from app.layout_view import LayoutView
from app.messages import grey
from app.open_folders import OpenFolders
from app.shell_api import Shell
from app.tables import CHANNEL_TITLES
from app.units import CHOICES, SI, UnitChoice
from pipeline.evaluation.metrics import CHANNELS, MODE_CHANNELS
from pipeline.runner import Result

ERROR_COLUMN = 3
"""Column of the error trace in :func:`app.rig_plots.channel_data` (drawn on its own right-hand axis)."""
CURSOR_SERIES = viser.uplot.Series(label="playback time", stroke="#000000", width=0,
                                   points={"show": True, "size": 10, "fill": "#000000"})
BASELINE_STYLE = {"stroke": "rgba(227, 119, 194, 0.6)", "width": 2.5, "dash": (8.0, 5.0)}
"""The pinned baseline's trace on the signal plots: dashed, wide, translucent pink — drawn after the current
trace (uPlot draws in series order), so the red shows through it where the two coincide."""


SIGNALS_FOLDER = "Signals: reproduced vs reference"
BODE_FOLDER = "Bode: washout blocks and accel path"
SPECTRA_FOLDER = "Measured gain and coherence"
PSD_FOLDER = "Power spectra: reference vs on the rig"
JOINTS_FOLDER = "Joints vs limits"


def spectra_top(result: Result) -> float:
    """Hz where the spectra plots end: Nyquist, or 4 × the judged band if lower (the verdict judges to band_hz)."""
    return min(0.5 / result.params.clik.period, 4 * result.params.metrics.band_hz)


def psd_data(result: Any, max_hz: float | None = None, units: UnitChoice = SI,
             ) -> tuple[tuple[np.ndarray, ...], tuple[str, ...]]:
    """Welch power spectral densities of the reference and of what the sensor reads on the rig (the ideal robot
    without a rig model), per judged channel: (f, then reference and on-rig per channel), unit²/Hz in ``units``,
    0 Hz dropped. Segments of 8 s (0.125 Hz resolution) or the whole run if shorter, Hann window, half overlap."""
    from scipy.signal import welch

    t = result.clik.t
    rate = 1.0 / float(t[1] - t[0])
    reproduced = rig_plots.judged_trace(result)
    columns: list[np.ndarray] = []
    labels = ["f (Hz)"]
    frequency = np.zeros(1)
    for name in MODE_CHANNELS[result.params.mode]:
        k = CHANNELS.index(name)
        unit, scale = units.channel(name)
        segment = min(t.size, int(8.0 * rate))
        frequency, reference = welch(result.reference[:, k] / scale, fs=rate, nperseg=segment)
        _, measured = welch(reproduced[:, k] / scale, fs=rate, nperseg=segment)
        columns += [reference, measured]
        labels += [f"reference {name} ({unit})²/Hz", f"on the rig {name} ({unit})²/Hz"]
    keep = frequency > 0 if max_hz is None else (frequency > 0) & (frequency <= max_hz)
    return (frequency[keep], *(c[keep] for c in columns)), tuple(labels)


def bode_series() -> tuple[viser.uplot.Series, ...]:
    """The filters' Bode series plus the black cutoff dots."""
    series = list(panels.series_config(plots.BODE_LABELS))
    series.append(viser.uplot.Series(label="cutoff", stroke="#000000", width=0,
                                     points={"show": True, "size": 9, "fill": "#000000"}))
    return tuple(series)


class AnalysisView:
    """The "Plots" tab (built inside the caller's ``with tabs.add_tab(...)``)."""

    def __init__(self, shell: Shell, panel: Any) -> None:
        """``panel``: the analysis panel this view is built in (the layout docks it, :mod:`app.layout_view`)."""
        self.shell = shell
        gui = shell.server.gui
        folders = shell.folders
        self._channel_labels: dict[int, tuple[str, ...]] = {}  # legend (with units) last sent per channel plot
        self._channel_data: list[tuple[np.ndarray, ...]] = []  # per channel plot, without the cursor column
        self._cursor_shown: tuple[float, float] = (-1.0, 0.0)  # (time drawn, when)
        self._bode_shown: Any = None  # the washout parameters the Bode plots show
        self._bode_wanted: Any = None  # the washout parameters they should show (drawn when their folder is open)
        self._full: Result | None = None  # the last whole result given to show(): what a folder opened draws
        self._fresh: set[str] = set()  # labels of the folders whose plots show it
        self._signals_wanted: tuple[Result, bool] | None = None  # (result, preview) the closed signals should show
        self.open_folders = OpenFolders(shell.server, self._draw_opened)
        self._shown: Result | None = None  # the result the plots show (redrawn on a unit or baseline change)
        self.baseline: Result | None = None  # the pinned baseline, overlaid on the signal plots
        self._axes_units: UnitChoice | None = None  # the units the signal plots' axes name
        self.verdict_md = gui.add_markdown("")  # the verdict line again, pinned on top of the plots
        self.layout = LayoutView(shell, panel)  # Analysis (wide plots, 3-D paused) or 3-D
        self.units = gui.add_dropdown(
            "units of force and rate", tuple(CHOICES), initial_value=shell.units.choice.label,
            hint="specific force in m/s² or mg, angular rate in rad/s or °/s: on every plot here and on the Sensor "
                 "test tab (its overlay and error table); files stay in SI")
        shell.guard.remember(self.units)
        self.units.on_update(lambda event: self._choose_units(event.client))
        shell.units.on_change(lambda _choice: self.redraw())
        with gui.add_folder(SIGNALS_FOLDER):
            gui.add_markdown(grey("wide grey = reference (what the train felt), red = on the rig (what the sensor "
                                  "will read), green = error (on the rig − reference), dashed grey = ideal robot "
                                  "(moves exactly as commanded), dashed pink = the pinned baseline, black dot = "
                                  "playback time; drag across one plot to zoom the time of all six, double-click "
                                  "to zoom out"))
            self.channel_plots = [
                panels.uplot(gui, f"{name} — {CHANNEL_TITLES[name]}", ("t (s)", "reference", "reproduced", "error"),
                             height=220, x_label="time (s)", sync="signals")
                for name in CHANNELS
            ]
            self._channel_axes(shell.units.choice)
        bode = gui.add_folder(BODE_FOLDER, expand_by_default=False)
        folders["bode"] = bode
        with bode:
            self.bode_note = gui.add_markdown(grey("dots: each block's cutoff"))
            labels = plots.BODE_LABELS + ("cutoff",)
            self.bode_mag = panels.uplot(gui, "washout blocks and accel path: magnitude", labels, log_x=True,
                                         x_label="frequency (Hz)", y_label="magnitude (dB)")
            self.bode_phase = panels.uplot(gui, "washout blocks and accel path: phase", labels, log_x=True,
                                           x_label="frequency (Hz)", y_label="phase (deg)")
            for handle in (self.bode_mag, self.bode_phase):
                handle.series = bode_series()
        with gui.add_folder(SPECTRA_FOLDER, expand_by_default=False):
            self.spectra_plot = panels.uplot(gui, "H1 gain |reproduced/reference| and coherence", ("f (Hz)", "gain"),
                                             log_x=True, x_label="frequency (Hz)", y_label="gain, coherence (–)")
            self._spectra_labels: tuple[str, ...] = ("f (Hz)", "gain")
        with gui.add_folder(PSD_FOLDER, expand_by_default=False):
            self.psd_plot = panels.uplot(gui, "power spectral density of the judged channels (Welch)",
                                         ("f (Hz)", "reference", "on the rig"), log_x=True,
                                         x_label="frequency (Hz)", y_label="PSD (unit²/Hz)")
            self._psd_labels: tuple[str, ...] = ()
        with gui.add_folder(JOINTS_FOLDER, expand_by_default=False):
            gui.add_markdown(grey("every joint quantity the verdict judges, as a fraction of its limit "
                                  "(dashed = the limit)"))
            self.joint_pos_plot = panels.uplot(gui, "position (±1 = limit)", ("t (s)", *(f"q{i}" for i in range(1, 9))),
                                               x_label="time (s)", y_label="position (±1 = limit)")
            self.joint_speed_plot = panels.uplot(gui, "speed (|q̇| / limit)", ("t (s)", *(f"q{i}" for i in range(1, 8))),
                                                 x_label="time (s)", y_label="|speed| / limit")
            joints = ("t (s)", *(f"q{i}" for i in range(1, 8)))
            self.joint_accel_plot = panels.uplot(gui, "acceleration (|q̈| / limit)", joints,
                                                 x_label="time (s)", y_label="|acceleration| / limit")
        self.rig_plots = rig_panel.RigPlots(gui, folders)
        self._sections: tuple[tuple[str, Any], ...] = (
            (SPECTRA_FOLDER, self._show_spectra), (PSD_FOLDER, self._show_psd), (JOINTS_FOLDER, self._show_joints),
            (self.rig_plots.bode_folder.label, lambda _result: self.rig_plots.update_bode()),
            (self.rig_plots.torque_folder.label, self.rig_plots.update_torques))
        """Each folder of plots but the signals and the filters' Bode (:meth:`show_bode`), and what draws its plots
        from a result."""

    def show_verdict(self, text: str) -> None:
        """The verdict line (markdown), kept at the top of the panel while the plots scroll."""
        self.verdict_md.content = f'<div class="ww-verdict">\n\n{text}\n\n</div>'

    def show_mode(self, state: dict[str, Any]) -> None:
        """The filters' Bode is for accelerometer mode only; say so in gyroscope mode."""
        accel = state["mode"] == "accel"
        self.bode_note.content = grey(
            "dots: each block's cutoff" if accel else
            "gyroscope mode has no washout filter (the attitude is reproduced in full); the curves are the "
            "accelerometer-mode blocks, shown for reference only")
        self.bode_mag.visible = self.bode_phase.visible = accel

    def _channel_axes(self, units: UnitChoice) -> None:
        """Each signal plot's axes in ``units``: the signal on the left, the error on its own right-hand axis (sent
        only when the units change)."""
        if units == self._axes_units:
            return
        self._axes_units = units
        for name, handle in zip(CHANNELS, self.channel_plots, strict=True):
            unit, _ = units.channel(name)
            handle.axes = (*panels.axes_config("time (s)", f"{name} ({unit})"),
                           viser.uplot.Axis(scale="err", side=1, size=60, label=f"error ({unit})",
                                            stroke="#2ca02c", grid={"show": False}))

    def _choose_units(self, client: Any) -> None:
        """The units dropdown changed (in some browser): every view that shows force or rate redraws."""
        guard = self.shell.guard
        guard.restore(self.units)
        problem = guard.problem(self.units)
        if problem is not None:
            self.units.value = self.shell.units.choice.label
            self.shell.notify("Value refused", problem, "red", client)
            return
        old = self.shell.units.choice.label
        if self.shell.units.set(str(self.units.value)):
            self.shell.announce(f"units {old} → {self.units.value}", client)

    def redraw(self) -> None:
        """Draw the shown result again (after a unit choice or a baseline change)."""
        with self.shell.lock:
            result = self._shown
            if self.units.value != self.shell.units.choice.label:
                self.units.value = self.shell.units.choice.label
            if result is None:
                self._channel_axes(self.shell.units.choice)
                return
            with self.shell.server.atomic():
                self.show(result)

    def show_baseline(self, baseline: Result | None) -> None:
        """Overlay ``baseline``'s judged traces on the signal plots (None: remove them)."""
        self.baseline = baseline
        self.redraw()

    def show(self, result: Result) -> None:
        """Every plot from ``result`` (caller holds ``server.atomic()``)."""
        self.show_signals(result)
        self._show_analysis(result)

    def show_signals(self, result: Result, preview: bool = False) -> None:
        """The six signal plots only (the coarse pass's ``preview``, issue 19 item 2: the folded Bode, spectra, joint
        and torque plots keep the last whole result until the next one, rather than being drawn twice per change).
        A preview's y ranges only grow (its seconds are a part of the run the whole result will show). While no
        browser shows their folder open, they are drawn when it is opened (:meth:`_draw_opened`)."""
        self._shown = result
        self._signals_wanted = (result, preview)
        if self.open_folders.is_open(SIGNALS_FOLDER):
            self._draw_signals(result, preview)

    def _draw_signals(self, result: Result, preview: bool) -> None:
        self._signals_wanted = None
        fill = 0.0 if preview else 0.5
        self._shown = result
        units = self.shell.units.choice
        t = result.clik.t
        cursor = self.shell.playback.time
        self._channel_data = []
        self._channel_axes(units)
        for index, handle in enumerate(self.channel_plots):
            data, labels = rig_plots.channel_data(t, result, index, units, self.baseline)
            if self._channel_labels.get(index) != labels:  # units in the legend, sent when they change
                series = [dict(s) for s in panels.series_config(labels, dashed=("ideal",))]
                series[ERROR_COLUMN]["scale"] = "err"
                if self.baseline is not None:
                    series[-1].update(BASELINE_STYLE)
                handle.series = (*series, CURSOR_SERIES)  # type: ignore[assignment]
                self._channel_labels[index] = labels
            self._channel_data.append(data)
            signals = tuple(c for k, c in enumerate(data) if k != ERROR_COLUMN)
            # fixed ranges (the cursor column is NaN but at one sample), kept while the new traces fit them
            scales = panels.scales_config(panels.steady_range(panels.shown_y_range(handle), plots.y_range(signals),
                                                              fill))
            error_range = plots.y_range((data[0], data[ERROR_COLUMN]))
            scales["err"] = {"auto": False, "range": panels.steady_range(panels.shown_y_range(handle, "err"),
                                                                          error_range, fill)}
            panels.assign_changed(handle, scales=scales)
            handle.data = plots.with_cursor(data, cursor)
        self._cursor_shown = (cursor, time.perf_counter())

    def _show_analysis(self, result: Result) -> None:
        """Every plot but the signals: the filters' Bode, the measured gain, the spectra, joints, the rig's plots; a
        folder no browser shows open keeps its plots until it is opened (:meth:`_draw_opened`)."""
        self.show_bode(result.params.accel_washout)
        self._full = result
        self.rig_plots.result = result
        self._fresh.clear()
        for label, draw in self._sections:
            if self.open_folders.is_open(label):
                draw(result)
                self._fresh.add(label)

    def _draw_opened(self) -> None:
        """A browser opened a folder (viser's thread): draw the folders now open that do not show the last result."""
        with self.shell.lock, self.shell.server.atomic():
            if self._signals_wanted is not None and self.open_folders.is_open(SIGNALS_FOLDER):
                self._draw_signals(*self._signals_wanted)
            if self._bode_wanted is not None:
                self.show_bode(self._bode_wanted)
            result = self._full
            if result is not None:
                for label, draw in self._sections:
                    if label not in self._fresh and self.open_folders.is_open(label):
                        draw(result)
                        self._fresh.add(label)

    def _show_spectra(self, result: Result) -> None:
        """The measured H1 gain and coherence of the judged channels."""
        spectra = result.metrics.spectra
        judged = [CHANNELS.index(c) for c in MODE_CHANNELS[result.params.mode]]
        band_hz = result.params.metrics.band_hz
        data, labels = plots.spectra_data(spectra.frequency, spectra.gain, spectra.coherence, judged, band_hz,
                                          max_hz=spectra_top(result))
        if labels != self._spectra_labels:
            self.spectra_plot.series = panels.series_config(labels, dashed=(labels[-1],))
            self._spectra_labels = labels
        self.spectra_plot.data = data

    def _show_psd(self, result: Result) -> None:
        """The reference's and the on-rig power spectra, y range kept in decades."""
        data, labels = psd_data(result, max_hz=spectra_top(result), units=self.shell.units.choice)
        if labels != self._psd_labels:
            self.psd_plot.series = panels.series_config(labels)
            self._psd_labels = labels
        positive = np.concatenate([c[c > 0] for c in data[1:]] or [np.ones(1)])
        wanted = np.log10([float(positive.min()), 2.0 * float(positive.max())])  # kept in decades (a log axis)
        shown = panels.shown_y_range(self.psd_plot)
        decades = None if shown is None else (float(np.log10(shown[0])), float(np.log10(shown[1])))
        kept = panels.steady_range(decades, (float(wanted[0]), float(wanted[1])), 0.7)
        y_range = shown if shown is not None and kept == decades else (float(10.0 ** kept[0]), float(10.0 ** kept[1]))
        panels.assign_changed(self.psd_plot, scales={"x": {"time": False, "distr": 3},
                                                     "y": {"distr": 3, "auto": False, "range": y_range}})
        self.psd_plot.data = data

    def _show_joints(self, result: Result) -> None:
        """The joints' position, speed and acceleration against their limits."""
        t = result.clik.t
        robot = result.robot
        names = robot.joint_names
        q, dq, ddq = rig_plots.judged_joints(result)  # the command sent to the robot: what the verdict judges
        data, labels = plots.joint_position_data(t, q, robot.q_min, robot.q_max, names)
        panels.assign_changed(self.joint_pos_plot,
                              series=panels.series_config(labels, dashed=("upper limit", "lower limit")))
        self.joint_pos_plot.data = data
        data, labels = plots.joint_speed_data(t, dq, robot.v_max, names)
        panels.assign_changed(self.joint_speed_plot, series=panels.series_config(labels, dashed=("limit",)))
        self.joint_speed_plot.data = data
        data, labels = plots.joint_acceleration_data(t, ddq, robot.a_max, names)
        panels.assign_changed(self.joint_accel_plot, series=panels.series_config(labels, dashed=("limit",)))
        self.joint_accel_plot.data = data

    def show_bode(self, washout: Any) -> None:
        """The filters' Bode plots of ``washout`` (analytic: drawn on a change, before the recompute ends; while
        their folder is closed in every browser, when it is opened)."""
        self._bode_wanted = washout
        if washout == self._bode_shown or not self.open_folders.is_open(BODE_FOLDER):
            return
        self._bode_shown = washout
        (magnitude, _), (phase, _) = plots.bode_data(washout)
        for handle, data in ((self.bode_mag, magnitude), (self.bode_phase, phase)):
            wanted = plots.y_range(data, slice(1, -1))  # the cutoff markers are NaN but at the cutoffs
            panels.assign_changed(handle, scales=panels.scales_config(
                panels.steady_range(panels.shown_y_range(handle), wanted), log_x=True))
            handle.data = data

    def move_cursor(self, t: float, playing: bool) -> None:
        """Move the playback cursor on the signal plots (playback thread): at most every 0.3 s when paused or
        scrubbed, every 2 s while playing (each move resends the decimated traces)."""
        shown, when = self._cursor_shown
        now = time.perf_counter()
        if t == shown or not self._channel_data or now - when < (2.0 if playing else 0.3) or \
                self._signals_wanted is not None:  # closed in every browser: drawn with the cursor when opened
            return
        self._cursor_shown = (t, now)
        with self.shell.server.atomic():
            for handle, data in zip(self.channel_plots, self._channel_data, strict=True):
                handle.data = plots.with_cursor(data, t)
