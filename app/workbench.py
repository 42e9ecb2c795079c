"""The browser workbench's shell: one shared parameter state, one worker, the result, and the views that show
them (Tune, Plots, Results, Robot, Sensor test, Campaign).

Run it with ``workbench serve [--host 127.0.0.1] [--port 8080] [--params FILE]`` (or ``make run``), then open
http://127.0.0.1:8080. It binds 127.0.0.1 unless told otherwise.

How it works:

* Each view is its own module and uses only the shell's public interface, :class:`app.shell_api.Shell`: no
  view imports this module. GUI callbacks only store the new value in one parameter dictionary (the single
  source of truth, SI units) and submit the validated :class:`~pipeline.files.params.ParameterSet` to one
  :class:`~app.worker.LatestWinsWorker`. While anything shown is refused or invalid, the verdict line says
  NOT COMPUTED (never PASS) and export and downloads are disabled; while a recompute runs, the previous verdict
  is greyed, a progress bar shows the stage and an estimate of the time left, and "Cancel recompute" stops it
  at the pipeline's next progress report (:class:`~app.worker.Cancelled`).
* The worker runs one :class:`~pipeline.runner.StagedPipeline` (only touched stages recompute); the latest
  request wins and stale results are dropped. When a result arrives it is swapped in as ``self.result`` and
  every view shows it.
* **Two browsers share everything.** GUI handles added through ``server.gui`` are server-wide in viser, so
  every connected client sees and edits the same parameters, the same result and the same playback clock.
  State changes are serialised by one lock and session files are written atomically, so two clients can
  neither crash the server nor corrupt a session. Notifications go to the client that acted, or to all when
  the event has no client (e.g. a recompute error).
"""

from __future__ import annotations

import contextlib
import html
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import viser

from app import security, server_guards
from app.analysis_view import AnalysisView
from app.campaign_tab import add_tab as add_campaign_tab
from app.history_view import HistoryView
from app.messages import grey, plain_message, screen_text
from app.odometry_view import add_odometry_tab
from app.page_script import install_page_script
from app.preview import PreviewWindow
from app.program_panel import add_tab as add_program_tab
from app.progress import STAGE_TITLES, time_left
from app.recompute import Recompute
from app.results_view import ResultsView, verdict_text
from app.rig_loop_view import add_tab as add_rig_loop_tab
from app.room_panel import keep_report
from app.scene import ArmView, Playback
from app.sensor_tab import add_sensor_tab
from app.sessions_view import SessionsView
from app.shell_api import Client
from app.tune_view import TuneView
from app.units import DisplayUnits
from app.worker import LatestWinsWorker
from pipeline.errors import ParameterError, WorkbenchError
from pipeline.files.params import ParameterSet, load_params, params_from_dict, params_to_dict
from pipeline.files.sessions import SESSIONS_DIR, ensure_default_session
from pipeline.runner import STAGES, Result
from pipeline.scenario.runs import describe_scenarios

Request = tuple[ParameterSet, PreviewWindow | None]
TOAST_SECONDS = 10.0
"""A toast closes after this long (issue 19 item 5); refusals of typed values sit next to their control."""


class Workbench:
    """The shell (satisfies :class:`app.shell_api.Shell`): state, worker, views. Built by :func:`build_workbench`."""

    def __init__(self, server: viser.ViserServer, params: ParameterSet, sessions_dir: Path = SESSIONS_DIR,
                 read_roots: security.ReadRoots | None = None) -> None:
        self.server = server
        self.sessions_dir = Path(sessions_dir)
        self.roots = read_roots or security.ReadRoots([self.sessions_dir])  # what a client may make it read
        self.guard = security.ControlGuard()  # each control's options/range, checked against client values
        server_guards.install(server, lambda title, body, client: self.notify(title, body, "red", client))
        self.recompute = Recompute()  # a coarse pass shown as a preview, then the whole run (issue 19 item 2)
        self.pipeline = self.recompute.pipeline  # the whole pass's stages
        self.state: dict[str, Any] = params_to_dict(params)
        self.result: Result | None = None
        self.result_window: PreviewWindow | None = None  # the preview window the shown result was computed on
        self.preview: tuple[Result, PreviewWindow, PreviewWindow | None] | None = None  # coarse pass shown (its
        # result, its window, the request's window) while the whole pass computes: never exported or pinned
        self.error: str | None = None  # the message shown for the last invalid input or failed recompute
        self.refused: dict[tuple[str, ...], str] = {}  # control path → why its shown value is not applied
        self.last_elapsed: float | None = None
        self.results = 0  # results shown so far
        self.lock = threading.RLock()
        self._toasts: dict[int, Any] = {}  # client id → its toast on screen (replaced, never stacked)
        self._toast_lock = threading.Lock()
        self._mirroring = threading.local()  # per thread: GUI values being mirrored, their callbacks ignored
        self._progress_shown = 0.0  # time of the last progress update sent
        self._run_started = 0.0
        self._stage_key, self._stage_t0 = "", 0.0
        self.folders: dict[str, Any] = {}
        self.units = DisplayUnits()  # one unit choice for force and rate, on the Plots and the Sensor test tab

        server.gui.configure_theme(control_width="large", show_share_button=False)
        install_page_script(server.gui)  # typed numbers apply on Enter or on leaving the box; labels tied
        server.gui.add_markdown("**Washout Workbench** — replay a train's motion on an IMU held by a robot")
        self.status = server.gui.add_markdown("starting…")
        self.clients_md = server.gui.add_markdown("")
        server.on_client_connect(lambda _client: self._on_clients())
        server.on_client_disconnect(lambda client: self._on_clients(client.client_id))
        self.progress = server.gui.add_progress_bar(0.0, visible=False, animated=True)
        self.cancel_button = server.gui.add_button("Cancel recompute", icon=viser.Icon.PLAYER_STOP, color="red",
                                                   visible=False, hint="stop the running recompute")
        self.cancel_button.on_click(lambda event: self.cancel(event.client))
        self.verdict_md = server.gui.add_markdown("")
        tabs = server.gui.add_tab_group()
        with tabs.add_tab("Tune", viser.Icon.ADJUSTMENTS):
            self.tune = TuneView(self)
        self.analysis_panel = server.gui.add_panel()  # signals beside the controls (issue 19 item 3)
        with self.analysis_panel.add_tab("Plots", viser.Icon.CHART_LINE):
            self.analysis = AnalysisView(self, self.analysis_panel)  # docks the panels per the page layout
            self.history = HistoryView(self, {b.path: b.label for b in self.tune.bindings if b.label},
                                       on_baseline=self.analysis.show_baseline)
        with tabs.add_tab("Results", viser.Icon.LIST_CHECK):
            self.results_view = ResultsView(self)
            self.tune.room_panel.build_results(server.gui)  # Results → Room to move, arm shows (issue 13)
            self.sessions = SessionsView(self)
        self.program_panel = add_program_tab(self, tabs)  # Robot → Export to robot (issue 10)
        self.sensor_tab = add_sensor_tab(self, tabs)  # Sensor test (issue 11 item 6)
        self.rig_loop = add_rig_loop_tab(self, tabs)  # Rig loop: learn from the measured run (issue 18 item 5)
        self.campaign_tab = add_campaign_tab(self, tabs)  # Campaign → auto-tune (issue 12)
        self.odometry_tab = add_odometry_tab(self, tabs)  # Odometry test (issue 20)
        self.view = ArmView(server)
        self.playback = Playback(self.view, self._on_frame)
        self.playback.on_tick = self._on_tick
        self.worker: LatestWinsWorker[Request, Result] = LatestWinsWorker(
            self._compute, self._on_result, self._on_error, self._on_busy, on_cancel=self._on_cancel
        )
        self.tune.update_visibility()

    # ----------------------------------------------------------------------------- the views' interface

    @property
    def syncing(self) -> bool:
        """True while *this* thread mirrors the state onto the controls. Thread-local: viser runs the callbacks
        of a value assigned from Python synchronously in the assigning thread, while a browser edit arrives on
        viser's thread pool — so the playback or worker thread mirroring never swallows a user's edit."""
        return getattr(self._mirroring, "active", False)

    @contextlib.contextmanager
    def quiet(self) -> Iterator[None]:
        """Assign GUI values without their callbacks storing anything (used to mirror the state)."""
        with self.lock:
            previous = self.syncing
            self._mirroring.active = True
            try:
                yield
            finally:
                self._mirroring.active = previous

    def notify(self, title: str, body: str, color: str, client: Client) -> None:
        """A toast that closes after :data:`TOAST_SECONDS` and replaces the page's previous one (no pile)."""
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for target in clients:
            with contextlib.suppress(Exception):  # a client that just left
                with self._toast_lock:
                    previous = self._toasts.pop(target.client_id, None)
                    if previous is not None:
                        previous.remove()
                    self._toasts[target.client_id] = target.add_notification(
                        screen_text(title), screen_text(body), color=color, auto_close_seconds=TOAST_SECONDS)

    def announce(self, text: str, client: Client) -> None:
        if client is None:
            return
        for other in list(self.server.get_clients().values()):
            if other.client_id != client.client_id:
                self.notify("Changed in another browser", f"{text}, from another browser", "blue", other)

    def _on_clients(self, leaving: int | None = None) -> None:
        """How many browsers share this workbench (each sees and edits the same state)."""
        count = len([c for c in self.server.get_clients() if c != leaving])
        self.clients_md.content = grey(f"{count} browser{'s' if count != 1 else ''} connected — they share every "
                                       "control and result" if count > 1 else "1 browser connected")

    def refusal_text(self) -> str:
        items = list(self.refused.values())
        more = f" (and {len(items) - 1} more)" if len(items) > 1 else ""
        return f"{items[0]}{more}"

    def builtin_scenarios(self) -> tuple[str, ...]:
        return tuple(name for name, _ in describe_scenarios())

    def update_session_list(self, select: str | None = None) -> None:
        self.sessions.update_session_list(select)

    def download_name(self, kind: str) -> str:
        return self.sessions.download_name(kind)

    def current_result(self) -> Result:
        result = self.result
        if result is None:
            raise ParameterError("no result yet; wait for the first recompute")
        if self.error is not None:
            raise ParameterError(f"the parameters shown are not computed ({self.error})")
        if params_to_dict(result.params) != self.state or self.worker.busy:
            raise ParameterError("the shown result is out of date; wait for the recompute to finish")
        if self.result_window is not None:
            raise ParameterError("preview shows a window of the run only; turn preview off to compute the whole run")
        return result

    def request(self, client: Client = None) -> bool:
        """Validate the current state and submit it; show the problem in on-screen words (and keep the shown
        result, greyed, with export disabled) if it is invalid."""
        with self.lock:
            self.analysis.show_mode(self.state)
            if self.refused:  # each refusal is shown next to its control (and in the verdict line): no toast
                self._show_error(self.refusal_text(), client, toast=False)
                return False
            try:
                params = params_from_dict(self.state)
                security.check_scenario_name(params.scenario.name, self.builtin_scenarios(), self.roots)
            except ParameterError as exc:
                self._show_error(plain_message(str(exc), self.tune.bindings), client)
                return False
            self.error = None
            self.analysis.show_bode(params.accel_washout)  # analytic: sent first, before the recompute starts
            self.worker.submit((params, self.tune.window()))
            self._refresh_verdict()
            return True

    def set_params(self, params: ParameterSet, client: Client = None) -> None:
        """Replace every parameter, mirror it on every control, recompute."""
        with self.lock:
            self.state = params_to_dict(params)
            self.refused.clear()
            self.tune.sync_controls()
            self.tune.update_visibility()
            self.request(client)

    # ------------------------------------------------------------------------------------ worker callbacks

    def _compute(self, request: Request) -> Result:
        params, window = request
        self._run_started = time.perf_counter()
        return self.recompute.run(params, window, self._on_progress, self.worker.check,
                                  lambda coarse, result: self._on_preview(request, coarse, result), keep_report)

    def _on_preview(self, request: Request, coarse: PreviewWindow, result: Result) -> None:
        """The coarse pass's result (worker thread): plots and verdict at once, labelled PREVIEW; dropped if a
        newer change came in (checked under the lock that submits changes, so it cannot be stale when shown)."""
        with self.lock:
            self.worker.check()
            self.preview = (result, coarse, request[1])
            with self.server.atomic():
                self.analysis.show_signals(result, preview=True)
                self._refresh_verdict()

    def _on_progress(self, stage: str, fraction: float) -> None:
        """Pipeline progress (worker thread): a user's cancel or a newer request stops the run here. Shows the
        stage, its share done and an estimate of the time left (this stage extrapolated from its progress, the
        later stages from the previous run's timings)."""
        self.worker.check()
        now = time.perf_counter()
        if fraction == 0.0 or self._stage_key != stage:
            self._stage_key, self._stage_t0 = stage, now
        if now - self._progress_shown < 0.25 and fraction not in (0.0, 1.0):
            return
        self._progress_shown = now
        index = STAGES.index(stage) + 1 if stage in STAGES else 1
        previous = self.result.timings if self.result is not None else {}
        left = time_left(stage, index, fraction, now - self._stage_t0, now - self._run_started, previous)
        estimate = "" if left is None else f", about {left:.0f} s left"
        self.progress.value = round(100.0 * (index - 1 + fraction) / len(STAGES), 1)
        self.status.content = (f"computing — stage {index}/{len(STAGES)}: {STAGE_TITLES.get(stage, stage)} "
                               f"{100 * fraction:.0f} %{estimate} ({now - self._run_started:.0f} s so far)")

    def _on_busy(self, busy: bool) -> None:
        self.progress.visible = busy
        self.cancel_button.visible = busy
        if busy:
            self.progress.value = 0.0
            last = "" if self.last_elapsed is None else f" (last recompute {self.last_elapsed:.2f} s)"
            self.status.content = f"computing…{last}"
        self._refresh_verdict()

    def cancel(self, client: Client = None) -> bool:
        """Stop the running recompute at its next progress report (the shown result stays, greyed)."""
        return self.worker.cancel()

    def _on_cancel(self, request: Request) -> None:
        self.preview = None
        self.error = "recompute cancelled; change a parameter to recompute"
        self.status.content = f"**cancelled** — {self.error}"
        self.notify("Recompute cancelled", "the shown result is for the previous parameters", "yellow", None)
        self._refresh_verdict()

    def _on_error(self, request: Request, exc: BaseException) -> None:
        if isinstance(exc, WorkbenchError):
            self._show_error(plain_message(str(exc), self.tune.bindings), None)
        else:
            self._show_error(f"Recompute failed ({type(exc).__name__}): {exc}", None)

    def _show_error(self, message: str, client: Client, *, toast: bool = True) -> None:
        self.error, self.preview = message, None
        kept = " — showing the last good result (greyed)" if self.result is not None else ""
        message = screen_text(message)
        self.status.content = f"**not computed:** {html.escape(message)}{kept}"  # it may quote typed text
        self._refresh_verdict()
        if toast:
            self.notify("Not recomputed", message, "red", client)

    def _on_result(self, request: Request, result: Result, elapsed: float) -> None:
        self.result, self.preview = result, None
        self.result_window = request[1]
        # a value refused while this was computing stays refused: the verdict must not turn back to PASS
        self.error = self.refusal_text() if self.refused else None
        self.last_elapsed = elapsed
        stages = ", ".join(f"{k} {v:.2f}" for k, v in result.timings.items() if v > 0.005)
        self.results += 1
        with self.server.atomic():  # plots and verdict in one batch, before the 3-D view's (issue 19 item 2)
            self.analysis.show(result)
            self.results_view.show(result)
            self.history.show(result)
            self.status.content = f"ready — result #{self.results}, last recompute {elapsed:.2f} s " \
                                  f"({stages or 'cached'})"
            self._refresh_verdict()
        self.view.show(result)
        self.tune.room_panel.show(result)
        self.program_panel.follow_robot()
        duration = float(result.clik.t[-1])
        self.playback.duration = duration
        self.results_view.set_duration(duration)
        self.playback.seek(min(self.playback.time, duration))

    def _refresh_verdict(self) -> None:
        """The verdict line and the export buttons follow the parameters shown: an invalid or not yet computed
        state never shows PASS, and nothing can be exported from it."""
        with self.lock:
            result, preview = self.result, self.preview
            problem = None if self.error is None else html.escape(self.error)  # it may quote typed text
            # not worker.busy: this runs inside the worker's delivery of the very result it judges
            current = result is not None and problem is None and \
                params_to_dict(result.params) == self.state and self.result_window == self.tune.window()
            if problem is not None:
                text = f"**NOT COMPUTED** — {problem}" + ("" if result is None else "  \n" + grey(
                    "shown below: the last computed parameters"))
            elif preview is not None and params_to_dict(preview[0].params) == self.state and \
                    preview[2] == self.tune.window():
                text = verdict_text(preview[0], preview[1], whole_run=True)  # its plots shown, whole run follows
            elif result is None:
                text = "computing the first result…"
            elif not current:
                old = verdict_text(result, self.result_window).replace("**", "")
                text = "recomputing…  \n" + grey(f"previous parameters: {old}")
            else:
                text = verdict_text(result, self.result_window)
            self.verdict_md.content = text
            self.analysis.show_verdict(text)
            windowed = current and self.result_window is not None
            passed = current and not windowed and result.metrics.verdict.passed
            why = problem or ("waiting for the recompute" if result is not None else "no result yet")
            self.sessions.refresh(current, windowed, passed, why)

    # ------------------------------------------------------------------------------------------- playback

    def _on_tick(self, t: float, playing: bool) -> None:
        self.analysis.move_cursor(t, playing)

    def _on_frame(self, t: float, flagged: list[str]) -> None:
        self.results_view.on_frame(t, flagged)

    def wait(self, timeout: float = 60.0) -> bool:
        """Block until the worker is idle (for tests and scripts)."""
        return self.worker.wait_idle(timeout)

    def close(self) -> None:
        self.worker.stop()
        self.playback.stop()


def build_workbench(
    server: viser.ViserServer, params: ParameterSet | None = None, *, sessions_dir: Path = SESSIONS_DIR,
    read_roots: security.ReadRoots | None = None,
) -> Workbench:
    """Build the GUI on ``server`` and start computing ``params`` (default: the built-in default set)."""
    app = Workbench(server, ParameterSet() if params is None else params, sessions_dir, read_roots)
    app.request()
    return app


def start(host: str = "127.0.0.1", port: int = 8080, params_path: str | None = None,
          allow_origins: tuple[str, ...] = (), verbose: bool = True,
          sessions_dir: Path = SESSIONS_DIR) -> tuple[viser.ViserServer, Workbench, str]:
    """Start the protected workbench (:mod:`app.security`): → (server, app, the URL to open, with its token)."""
    params = ParameterSet() if params_path is None else load_params(params_path)
    ensure_default_session(sessions_dir)
    roots = security.ReadRoots([sessions_dir])
    for named in (params_path, params.scenario.name if params.scenario.name.lower().endswith(".csv") else None):
        if named:  # files named on the command line may be read
            roots.allow_file(named)
    server = server_guards.quiet_server(host, port, verbose)  # viser's own URL table has no token (issue 21 L8)
    token = security.new_token()
    origins = security.own_origins(host, server.get_port()) | {o.rstrip("/") for o in allow_origins}
    security.protect_server(server, security.ConnectionPolicy(origins, token))
    app = build_workbench(server, params, sessions_dir=Path(sessions_dir), read_roots=roots)
    return server, app, security.launch_url(host, server.get_port(), token)


def serve(host: str = "127.0.0.1", port: int = 8080, params_path: str | None = None,
          allow_origins: tuple[str, ...] = ()) -> None:
    """Start the workbench and block until interrupted (Ctrl-C)."""
    server, app, url = start(host, port, params_path, allow_origins, verbose=False)  # viser: URLs without token
    print(f"Washout Workbench on {url} — Ctrl-C to stop")
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        app.close()
        server.stop()
