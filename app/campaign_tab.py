"""The workbench's "Campaign" tab: auto-tune the current scenario and robot (issue 12 item 4).

A tune (:func:`pipeline.campaign.tune.start_tune` on :func:`pipeline.campaign.tune.config_for_params` of the
parameters on screen) runs in a background thread; its runs execute in **one worker process** (``workers=1``):
this machine has two cores, so one is left to the GUI process and its slider recomputes, which never wait for
the tune. The first trial includes the worker's start-up (loading the compiled kernels, about 10 s here), so the
ETA settles after it.

The tab shows the search space in words (the default ranges of :func:`pipeline.campaign.tune.default_ranges` for
the current mode), a trial budget (refused in words outside :data:`BUDGET_RANGE`, never clamped), Start/Cancel,
live progress (trials done / budget, best objective — worst judged NRMSE, in % — elapsed and ETA), a scatter of
the trials (objective vs a parameter picked in a dropdown; feasible and infeasible trials in two colours; the
default parameters' trial ringed), a table of the best trials, "Load best" (through
:meth:`app.shell_api.Shell.set_params`, so every control follows and the normal recompute runs) and "Save
tune result" (:func:`pipeline.campaign.tune.save_tune`: ``sessions/NAME.json`` or ``NAME.draft.json`` plus
``NAME.study/``, with the workbench's session-name rules).

Threads: trial callbacks arrive on the tune's thread and a monitor thread refreshes elapsed/ETA; both take the
workbench lock (``Shell.lock``) before touching any GUI handle, as the worker's callbacks do.
"""

from __future__ import annotations

import html
import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np
import viser
import viser.uplot

from app import panels
from app.number_field import NumberField
from app.panels import fmt
from pipeline.campaign.paths import get_value
from pipeline.campaign.spec import TuneRange
from pipeline.errors import ParameterError, WorkbenchError
from pipeline.files.params import ParameterSet, params_from_dict

if TYPE_CHECKING:
    from app.shell_api import Shell
    from pipeline.campaign.tune import TrialRow, TuneConfig, TuneHandle

BUDGET_RANGE = (2, 500)
"""Trials per tune: at least the defaults and one more; 500 × a few seconds is an afternoon on this machine."""
WORKERS = 1
"""Worker processes of a tune started here: one of the machine's two cores, the other stays with the GUI."""
BEST_SHOWN = 3  # columns beside the defaults: more do not fit the panel's width
FEASIBLE_COLOR, INFEASIBLE_COLOR, DEFAULT_COLOR = "#1f77b4", "#d62728", "#000000"

WORDS: dict[str, tuple[str, str]] = {
    "translation_cutoff_hz": ("translation cutoff x/y", "Hz"),
    "translation_damping": ("translation damping ζ x/y", "–"),
    "translation_order": ("translation filter order x/y", ""),
    "accel_washout.drift_cutoff_hz": ("drift cutoff", "Hz"),
    "accel_washout.drift_damping": ("drift damping ζ_d", "–"),
    "tilt_cutoff_hz": ("tilt cutoff x/y", "Hz"),
    "clik.position_gain": ("Kp position gain", "1/s"),
    "clik.orientation_gain": ("Ko orientation gain", "1/s"),
    "clik.null_space_gain": ("null-space gain k0", "–"),
}
"""Screen words and unit of each default range (the Tune tab's labels); other ranges show their name."""


def words(name: str) -> str:
    """``"translation cutoff x/y (Hz)"``: a range as the screen names it, unit in brackets."""
    label, unit = WORDS.get(name, (name, ""))
    return f"{label} ({unit})" if unit else label


def describe_range(r: TuneRange, state: dict[str, Any]) -> str:
    """One line of the search space: words, range or choices, scale, and whether the current set uses it."""
    if r.choices is not None:
        span = "one of " + ", ".join(str(c) for c in r.choices)
    else:
        span = f"{fmt(r.low, 3)}–{fmt(r.high, 3)}{' (log scale)' if r.log else ''}"
    unused = ""
    if r.name == "tilt_cutoff_hz" and state.get("accel_washout", {}).get("split") != "classical":
        unused = " — not used by the current complementary split"
    if r.name == "clik.null_space_gain" and state.get("clik", {}).get("variant") != "manipulability":
        unused = " — not used by the current quaternion CLIK"
    return f"{words(r.name)}: {span}{unused}"


def x_range(r: TuneRange) -> tuple[float, float]:
    """The scatter's x range: the whole search range (choices: half a step either side)."""
    if r.choices is not None:
        values = [float(c) for c in r.choices]
        return min(values) - 0.5, max(values) + 0.5
    if r.log:
        return r.low / 1.1, r.high * 1.1
    pad = 0.03 * (r.high - r.low)
    return r.low - pad, r.high + pad


def default_trial(config: TuneConfig) -> int | None:
    """Number of the trial that evaluates the default (base) parameters: trial 0 when the base set's values lie
    inside every range (the tune enqueues them first), else None (the tune evaluates them beside the study)."""
    for r in config.ranges:
        values = {float(get_value(config.base, path)) for path in r.paths}
        if len(values) != 1:
            return None
        value = values.pop()
        inside = value in [float(c) for c in r.choices] if r.choices is not None else r.low <= value <= r.high
        if not inside:
            return None
    return 0


def scatter_data(rows: list[dict[str, Any]], parameter: str, default: int | None) -> tuple[np.ndarray, ...]:
    """(x, feasible %, infeasible %, default %): one row per trial with an objective, sorted by x (uPlot needs a
    sorted x), NaN where a trial is not in that series. Failed trials (no objective) are left out."""
    judged = sorted((r for r in rows if r.get("objective") is not None and r.get(parameter) is not None),
                    key=lambda r: (float(r[parameter]), r["trial"]))
    x = np.array([float(r[parameter]) for r in judged])
    y = np.array([100.0 * float(r["objective"]) for r in judged])
    feasible = np.array([r["state"] == "feasible" for r in judged], dtype=bool)
    marked = np.array([r["trial"] == default for r in judged], dtype=bool)
    nan = np.full(x.shape, np.nan)
    return x, np.where(feasible, y, nan), np.where(feasible, nan, y), np.where(marked, y, nan)


def y_scale(objectives: np.ndarray) -> tuple[tuple[float, float], bool]:
    """(y range, log?) of the scatter: log when the objectives span more than ×3 (one poor trial would
    otherwise squash the cluster near the best), linear from 0 otherwise."""
    values = objectives[np.isfinite(objectives) & (objectives > 0)]
    if values.size == 0:
        return (0.0, 10.0), False
    low, high = float(values.min()), float(values.max())
    if high > 3.0 * low:
        return (low / 1.25, high * 1.25), True
    return (0.0, high * 1.1), False


def _duration(seconds: float) -> str:
    seconds = max(0.0, seconds)
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds // 60:.0f} min {seconds % 60:02.0f} s"


def progress_text(done: int, budget: int, best: float | None, elapsed: float, state: str) -> str:
    """``trials 3 / 6 · best NRMSE 4.44 % · elapsed 12 s · ETA 8 s`` (ETA from the mean time per trial)."""
    best_text = f"{fmt(100.0 * best, 3)} %" if best is not None else "– (no feasible trial yet)"
    if state != "running":
        eta = state
    elif done == 0:
        eta = "ETA after the first trial (it includes the worker's start-up)"
    else:
        eta = f"ETA {_duration(elapsed / done * (budget - done))}"
    return f"trials **{done} / {budget}** · best NRMSE **{best_text}** · elapsed {_duration(elapsed)} · {eta}"


def best_table(rows: list[dict[str, Any]], config: TuneConfig, default: int | None,
               shown: int = BEST_SHOWN) -> str:
    """Markdown: the best feasible trials (columns) — objective and every tuned value — beside the defaults."""
    feasible = sorted((r for r in rows if r["state"] == "feasible"), key=lambda r: (r["objective"], r["trial"]))
    columns = feasible[:shown]
    base = next((r for r in rows if r["trial"] == default), None) if default is not None else None
    if not columns:
        return "no feasible trial yet"
    heads = [f"#{r['trial']}" for r in columns] + (["defaults"] if base is not None else [])
    picked = columns + ([base] if base is not None else [])
    lines = ["| | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    lines.append("| **NRMSE (%)** | " + " | ".join(
        "–" if r["objective"] is None else fmt(100.0 * r["objective"], 3) for r in picked) + " |")
    lines.append("| verdict | " + " | ".join("PASS" if r["passed"] else "fail" for r in picked) + " |")
    for r in config.ranges:
        lines.append(f"| {html.escape(words(r.name))} | " + " | ".join(
            fmt(float(row[r.name]), 3) if isinstance(row.get(r.name), int | float) else "–" for row in picked) + " |")
    return "\n".join(lines)


def add_tab(app: Shell, tabs: Any) -> CampaignTab:
    """The "Campaign" tab; the one call shell makes."""
    with tabs.add_tab("Campaign", viser.Icon.CHART_DOTS):
        return CampaignTab(app)


class CampaignTab:
    """Budget, search space, Start/Cancel, progress, scatter, best trials, Load best, Save tune result."""

    def __init__(self, app: Shell, workers: int = WORKERS) -> None:
        from pipeline.campaign.tune import default_ranges

        self.app = app
        self.workers = workers  # tests may use 0 (inline) where the worker's start-up would dominate
        self.handle: TuneHandle | None = None
        self.default: int | None = None
        self.started = 0.0
        self.scatter_rows: list[dict[str, Any]] = []  # what the scatter was last drawn from
        self._names: dict[str, TuneRange] = {}  # dropdown label → range
        gui = app.server.gui
        with gui.add_folder("Auto-tune this scenario and robot"):
            gui.add_markdown("<small>optuna TPE searches the ranges below for the lowest worst judged NRMSE of the "
                             "current scenario on the current robot, under every feasibility limit (joint position, "
                             "speed, acceleration, torque, CLIK tracking). The runs use one worker process (one of "
                             "this machine's two cores); sliders keep recomputing meanwhile.</small>")
            self.budget = NumberField(gui, "trial budget (trials)", 40.0,
                                      hint=f"how many parameter sets to try, {BUDGET_RANGE[0]}–{BUDGET_RANGE[1]}; "
                                              "trial 0 is the current parameters")
            self.budget_binding = panels.Binding(("campaign", "trials"), self.budget, label="trial budget",
                                                 unit="trials", limits=lambda _s: BUDGET_RANGE)
            self.space_md = gui.add_markdown("")
            self.start_button = gui.add_button("Start tune", icon=viser.Icon.PLAYER_PLAY,
                                               hint="start a tune from the parameters on screen")
            self.cancel_button = gui.add_button("Cancel tune", icon=viser.Icon.PLAYER_STOP, color="red",
                                                disabled=True, hint="stop after the trial in flight; keeps the "
                                                                    "finished trials")
            self.progress = gui.add_progress_bar(0.0, visible=True)
            self.progress_md = gui.add_markdown("no tune yet")
        with gui.add_folder("Trials"):
            self.parameter = gui.add_dropdown("x axis parameter", ("(start a tune)",),
                                              hint="which tuned parameter the scatter's x axis shows")
            self.parameter_md = gui.add_markdown("")  # a refused pick, in words next to the dropdown
            self.scatter = gui.add_uplot(
                (np.array([0.0, 1.0]),) + tuple(np.full(2, np.nan) for _ in range(3)),
                self._series(), title="trials: objective vs parameter", height=260,
                scales=self._scales((0.0, 1.0), (0.0, 10.0), False), axes=panels.axes_config("parameter", "NRMSE (%)"),
                cursor={"drag": {"x": True, "y": True, "uni": 20}}, legend={"show": False},  # legend: below
            )
            gui.add_markdown(f'<small><span style="color:{FEASIBLE_COLOR}">●</span> feasible · '
                             f'<span style="color:{INFEASIBLE_COLOR}">●</span> infeasible (breaks a limit) · '
                             "ringed: the default parameters (trial 0) · failed trials are not drawn · "
                             "y is logarithmic when the objectives span more than ×3</small>")
            self.table_md = gui.add_markdown("")
        with gui.add_folder("Result"):
            self.load_button = gui.add_button("Load best", icon=viser.Icon.UPLOAD, disabled=True,
                                              hint="apply the best feasible parameter set so far to the workbench "
                                                   "(every control follows, the run recomputes)")
            self.tune_name = gui.add_text("tune session name", "tuned",
                                          hint="saved under this name in the server's sessions folder (as a draft if "
                                               "its verdict fails), the study beside it")
            self.save_button = gui.add_button("Save tune result", icon=viser.Icon.DEVICE_FLOPPY, disabled=True,
                                              hint="when the tune has ended (finished or cancelled)")
            self.result_md = gui.add_markdown("")
        for handle in (self.budget, self.parameter, self.tune_name):
            app.guard.remember(handle)
        self.start_button.on_click(lambda event: self.start(event.client))
        self.cancel_button.on_click(lambda event: self.cancel(event.client))
        self.load_button.on_click(lambda event: self.load_best(event.client))
        self.save_button.on_click(lambda event: self._on_save(event.client))
        self.budget.on_update(lambda event: self._check_budget(event.client))
        self.parameter.on_update(lambda event: self._on_parameter(event.client))
        self.describe_space(default_ranges(self._params_or_default()))

    # --------------------------------------------------------------------------------------------- inputs

    @staticmethod
    def _series() -> tuple[viser.uplot.Series, ...]:
        def dots(label: str, color: str, size: int, fill: str) -> viser.uplot.Series:
            return viser.uplot.Series(label=label, stroke=color, width=0,
                                      points={"show": True, "size": size, "fill": fill, "stroke": color, "width": 2})

        return (viser.uplot.Series(label="parameter"), dots("feasible", FEASIBLE_COLOR, 7, FEASIBLE_COLOR),
                dots("infeasible", INFEASIBLE_COLOR, 7, INFEASIBLE_COLOR),
                dots("defaults", DEFAULT_COLOR, 14, "rgba(0,0,0,0)"))

    @staticmethod
    def _scales(x: tuple[float, float], y: tuple[float, float], log_x: bool, log_y: bool = False) -> dict[str, Any]:
        scales = panels.scales_config(y, log_x=log_x)  # fixed ranges: NaN-holed series break uPlot's auto range
        scales["x"].update(auto=False, range=(float(x[0]), float(x[1])))
        if log_y:
            scales["y"]["distr"] = 3
        return scales

    def _params_or_default(self) -> ParameterSet:
        try:
            return params_from_dict(self.app.state)
        except ParameterError:
            return ParameterSet()

    def describe_space(self, ranges: tuple[TuneRange, ...]) -> None:
        items = "".join(f"<li>{html.escape(describe_range(r, self.app.state))}</li>" for r in ranges)
        self.space_md.content = f"<small>Tuned (defaults of the current mode):<ul>{items}</ul></small>"

    def _check(self, handle: Any) -> str | None:
        """The guard's words for a value no control can hold (restoring options/range a client changed)."""
        self.app.guard.restore(handle)
        return self.app.guard.problem(handle)

    def _check_budget(self, client: viser.ClientHandle | None) -> str | None:
        why = self._check(self.budget) or self.budget_binding.refusal(self.budget.value, self.app.state)
        value = self.budget.value
        if why is None and float(value) != int(value):
            why = f"trial budget {fmt(float(value), 4)} is not a whole number of trials; type a whole number"
        if why is not None:
            self.progress_md.content = f"**Not applied**: {html.escape(why)}"
            self.app.notify("Trial budget refused", why, "red", client)
        return why

    def _on_parameter(self, client: viser.ClientHandle | None) -> None:
        """A refused pick keeps the last valid parameter, with the refusal next to the dropdown (issue 19 item 4;
        it used to jump to the first option)."""
        if self.app.syncing:
            return
        with self.app.quiet():  # putting the last valid value back is not a user's pick
            why = self.app.guard.enforce(self.parameter)
        with self.app.lock:
            self.parameter_md.content = "" if why is None else f"**Not applied**: {html.escape(why)}"
            if why is not None:
                self.app.notify("Value refused", why, "red", client)
                return
            self._draw()

    # ------------------------------------------------------------------------------------------ the tune

    @property
    def running(self) -> bool:
        return self.handle is not None and not self.handle.done

    def start(self, client: viser.ClientHandle | None = None) -> bool:
        """Start a tune of the parameters on screen; refused in words while one runs or an input is refused."""
        from pipeline.campaign.tune import config_for_params, start_tune

        with self.app.lock:
            if self.running:
                why = "a tune is running; cancel it or wait for it to end before starting another"
                self.app.notify("Tune not started", why, "red", client)
                return False
            if self._check_budget(client) is not None:
                return False
            if self.app.refused:
                why = f"a control is refused ({self.app.refusal_text()}); fix it first"
                self.progress_md.content = f"**Not started**: {html.escape(why)}"
                self.app.notify("Tune not started", why, "red", client)
                return False
            try:
                params = params_from_dict(self.app.state)
                config = config_for_params(params, int(self.budget.value), workers=self.workers)
            except (WorkbenchError, OSError) as exc:
                self.progress_md.content = f"**Not started**: {html.escape(str(exc))}"
                self.app.notify("Tune not started", str(exc), "red", client)
                return False
            self.describe_space(config.ranges)
            self.default = default_trial(config)
            names = tuple(words(r.name) for r in config.ranges)
            self._names = {words(r.name): r for r in config.ranges}
            if tuple(self.parameter.options) != names:
                with self.app.quiet():  # viser re-assigns the value when the options change: not a user's pick
                    self.parameter.options = names
                    self.parameter.value = names[0]
                self.app.guard.remember(self.parameter)
            self.scatter_rows = []
            self.table_md.content = ""
            self.result_md.content = ("" if self.default is not None else
                                      "the default parameters lie outside the search ranges: no trial is ringed")
            self.progress.value = 0.0
            self.started = time.perf_counter()
            self.handle = start_tune(config, self._on_trial)
            self.start_button.disabled = self.save_button.disabled = self.load_button.disabled = True
            self.cancel_button.disabled = False
            self._show_progress()
            self._draw()
            threading.Thread(target=self._monitor, args=(self.handle,), name="tune-monitor", daemon=True).start()
            return True

    def cancel(self, client: viser.ClientHandle | None = None) -> bool:
        """Ask the running tune to stop after the trial in flight."""
        with self.app.lock:
            if not self.running:
                self.app.notify("Nothing to cancel", "no tune is running", "red", client)
                return False
            assert self.handle is not None
            self.handle.cancel()
            self.progress_md.content += " · cancelling after the trial in flight…"
            return True

    def wait(self, timeout: float = 120.0) -> bool:
        """Block until the tune and its final screen update are done (tests, scripts)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.app.lock:
                if self.handle is None or (self.handle.done and not self.start_button.disabled):
                    return True
            time.sleep(0.05)
        return False

    def _on_trial(self, row: TrialRow, done: int, total: int) -> None:
        """Called on the tune's thread after every trial."""
        with self.app.lock:
            self.progress.value = 100.0 * done / total
            self._show_progress()
            self._draw()

    def _monitor(self, handle: TuneHandle) -> None:
        """Refresh elapsed/ETA once a second; show the end state when the tune ends."""
        while not handle.done:
            handle.wait(1.0)
            if not handle.done:
                with self.app.lock:
                    if handle is self.handle:
                        self._show_progress()
        with self.app.lock:
            if handle is not self.handle:
                return
            self._show_progress()
            self._draw()
            self.start_button.disabled = False
            self.cancel_button.disabled = True
            outcome = handle.outcome
            self.load_button.disabled = handle.best_params() is None
            self.save_button.disabled = outcome is None or outcome.best is None
            if handle.error is not None:
                self.result_md.content = f"**Tune failed**: {html.escape(str(handle.error))}"
            elif outcome is not None:
                base = outcome.baseline.objective
                best = outcome.best.objective if outcome.best is not None else None
                if best is None:
                    self.result_md.content = "no feasible trial: nothing to load or save"
                else:
                    versus = f" vs {fmt(100.0 * base, 3)} % for the defaults" if base is not None else ""
                    self.result_md.content = (f"best: trial #{outcome.best.number}, NRMSE {fmt(100.0 * best, 3)} %"
                                              f"{versus}; verdict {'PASS' if outcome.best.passed else 'fails'}")

    def _state_word(self) -> str:
        handle = self.handle
        if handle is None or not handle.done:
            return "running"
        if handle.error is not None:
            return "failed"
        return "cancelled" if handle.outcome is not None and handle.outcome.cancelled else "finished"

    def _show_progress(self) -> None:
        if self.handle is None:
            return
        rows = self.handle.rows()
        feasible = [r["objective"] for r in rows if r["state"] == "feasible"]
        elapsed = (self.handle.outcome.wall_time if self.handle.done and self.handle.outcome is not None
                   else time.perf_counter() - self.started)
        failed = sum(r["state"] == "failed" for r in rows)
        text = progress_text(len(rows), self.handle.config.trials, min(feasible) if feasible else None, elapsed,
                             self._state_word())
        self.progress_md.content = text + (f" · {failed} failed" if failed else "")

    def _draw(self) -> None:
        """Scatter and table from the trials so far (caller holds the workbench lock)."""
        if self.handle is None:
            return
        rows = self.handle.rows()
        self.scatter_rows = rows
        r = self._names.get(self.parameter.value)
        if r is None:
            return
        x, *ys = scatter_data(rows, r.name, self.default)
        objectives = np.concatenate([y[np.isfinite(y)] for y in ys])
        y, log_y = y_scale(objectives)
        self.scatter.scales = self._scales(x_range(r), y, r.log and r.choices is None, log_y)
        self.scatter.axes = panels.axes_config(words(r.name), "worst judged NRMSE (%)")
        if x.size == 0:
            x, ys = np.array([x_range(r)[0]]), [np.full(1, np.nan)] * 3
        self.scatter.data = (x, *ys)
        self.table_md.content = best_table(rows, self.handle.config, self.default)

    # ----------------------------------------------------------------------------------------- results

    def load_best(self, client: viser.ClientHandle | None = None) -> bool:
        """Apply the best feasible set so far through the workbench's normal path (controls follow, recompute)."""
        handle = self.handle
        best = handle.best_params() if handle is not None else None
        if best is None:
            self.app.notify("Nothing to load", "no feasible trial yet", "red", client)
            return False
        self.app.set_params(best, client)
        self.app.notify("Best parameters loaded", "the workbench recomputes them now", "green", client)
        return True

    def _on_save(self, client: viser.ClientHandle | None) -> None:
        why = self._check(self.tune_name)  # a client may send any text: the guard's length rule first
        if why is not None:
            self.app.notify("Tune not saved", why, "red", client)
            return
        self.save(self.tune_name.value, client)

    def save(self, name: str, client: viser.ClientHandle | None = None) -> dict[str, Any] | None:
        """Save the ended tune's best set as a session plus its study; refused in words (existing name too)."""
        from pipeline.campaign.tune import save_tune
        from pipeline.files.sessions import session_path

        with self.app.lock:
            handle = self.handle
            try:
                if handle is None or not handle.done or handle.outcome is None:
                    raise ParameterError("tune: save it once it has ended (finished or cancelled)")
                outcome = handle.outcome
                if outcome.best is None:
                    raise ParameterError("tune: no feasible trial; nothing to save")
                target = session_path(name, draft=not outcome.best.passed, directory=self.app.sessions_dir)
                if target.exists():
                    raise ParameterError(f"session {target.name} exists; choose another tune session name")
                paths = save_tune(outcome, name, directory=self.app.sessions_dir)
            except (ParameterError, OSError) as exc:
                self.app.notify("Tune not saved", str(exc), "red", client)
                return None
            self.app.update_session_list()
            self.result_md.content += f" · saved {html.escape(paths['params'].name)} and {paths['study'].name}/"
        self.app.notify("Tune saved", f"{paths['params'].name} in the server's sessions folder", "green", client)
        return paths

