"""The page's layout, which the user switches (issue 19 items 2 and 3): **Analysis** (the default: wide plots
beside the controls, the 3-D view paused) or **3-D** (the arm between the controls and narrower plots).

Why a switch: on this machine the 3-D view is software-rendered WebGL, and every frame it draws is read back for
the compositor (``GLES2::ReadPixels`` in a Chrome trace: 1.0–1.5 s of the page's main thread per change, besides
viser's once-a-second heartbeat frame; ``bench/bench_browser.py --profile``). While tuning, the plots are what the
engineer reads, so the Analysis layout takes the 3-D view out of the page (:data:`HIDE_3D_STYLE`) and gives its
width to the plots. The scene still receives every update (the arm's pose of the last result, the playback), so
switching to 3-D shows the current arm at once.

The layout is shared by every browser, like every control (viser's panels are server-wide); a switch in one
browser is announced in the others.
"""

from __future__ import annotations

from typing import Any

from app.messages import grey
from app.shell_api import Shell

LAYOUT_LABEL = "page layout"
ANALYSIS = "Analysis — wide plots, 3-D view paused"
THREE_D = "3-D — the arm beside narrower plots"
LAYOUTS = (ANALYSIS, THREE_D)

CONTROLS_WIDTH = 440
"""Pixels of the controls (docked left), in both layouts."""
ANALYSIS_WIDTHS = {ANALYSIS: 1040, THREE_D: 600}
"""Pixels of the analysis panel (docked right) per layout. Analysis: 1600 − 440 − 120 on a 1600 px screen, so the
signal plots are ≥ 900 px wide (issue 19 item 3) and viser's dock keeps its minimum 120 px of scene
(``client/src/dock/types.ts`` ``MIN_CANVAS_PX``; on a narrower screen it shrinks both panels in proportion).
3-D: the scene gets 560 px of a 1600 px screen. Docking the analysis panel left too was tried: viser then ignores
its width (plots 261 px)."""

HIDE_3D_STYLE = ("div:has(> div > div > canvas[data-engine]) {position: fixed !important; left: -10000px !important; "
                 "top: 0 !important; width: 8px !important; height: 8px !important; overflow: hidden !important;}")
"""CSS that takes viser's 3-D view off the page: the div that viser's ``ViewerCanvas`` watches with an
IntersectionObserver (``client/src/App.tsx``: ``useInView`` on the wrapper of react-three-fiber's canvas, which
three.js marks ``data-engine``) is moved out of the viewport and shrunk to 8 × 8 px. Out of view, viser mounts
``DisableRender`` and renders no frame (neither the 1 s heartbeat nor the 250 ms after each scene change), and the
page reads no WebGL frame back; should a frame be drawn anyway, it is 8 × 8 px. Messages that change the scene are
still applied (viser drains its queue in the frame callbacks, which still run). ``display: none`` was tried first:
in 5 of 7 runs of the browser test, frames kept being drawn (into a 1600 × 1000 buffer nobody saw)."""
PAUSED_NOTE_STYLE = ("div:has(> div > div > div > canvas[data-engine])::before {content: '3-D view paused (see page "
                     "layout)'; position: absolute; inset: 40% 0 auto 0; text-align: center; color: #868e96; "
                     "font-size: 13px; writing-mode: vertical-rl; margin: auto;}")
"""A word in the strip the 3-D view leaves, so the empty strip explains itself."""


def layout_style(layout: str) -> str:
    """The page CSS of ``layout`` (HTML for a viser html element; empty for the 3-D layout)."""
    return f"<style>{HIDE_3D_STYLE} {PAUSED_NOTE_STYLE}</style>" if layout == ANALYSIS else ""


class LayoutView:
    """The layout dropdown (built where the caller's GUI context is) and the docking of the two panels."""

    def __init__(self, shell: Shell, analysis_panel: Any) -> None:
        self.shell = shell
        gui = shell.server.gui
        self.panel = analysis_panel
        self.control = gui.add_dropdown(
            LAYOUT_LABEL, LAYOUTS, initial_value=ANALYSIS,
            hint="Analysis: the plots take the width and the 3-D view pauses (a change shows sooner); 3-D: the arm "
                 "replaying the run between the controls and the plots")
        shell.guard.remember(self.control)
        self.control.on_update(self._choose)
        self.style = gui.add_html("")
        self.note = gui.add_markdown("")
        self.layout = ""
        self.apply(ANALYSIS)

    def apply(self, layout: str) -> None:
        """Dock the panels at ``layout``'s widths and show or pause the 3-D view."""
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        self.layout = layout
        gui = self.shell.server.gui
        gui.main_panel.dock_left()
        gui.main_panel.set_width(CONTROLS_WIDTH)
        self.panel.dock_right()
        self.panel.set_width(ANALYSIS_WIDTHS[layout])
        self.style.content = layout_style(layout)
        self.note.content = grey("the 3-D view is paused; choose the 3-D layout to see the arm replay the run"
                                 if layout == ANALYSIS else "")

    def _choose(self, event: Any) -> None:
        problem = self.shell.guard.enforce(self.control)
        if problem is not None:
            self.shell.notify("Value refused", problem, "red", event.client)
            return
        old, new = self.layout, str(self.control.value)
        if new != old:
            self.apply(new)
            self.shell.announce(f"page layout {old.split(' ')[0]} → {new.split(' ')[0]}", event.client)
