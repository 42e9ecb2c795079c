"""GUI controls, one small function per panel.

Every parameter control is a :class:`Binding`: a GUI handle, the path of its value in the parameter
dictionary (:func:`pipeline.files.params.params_to_dict`), the two conversions between the SI value inside and
the unit shown, and the range the shown value must lie in. Every number a user can type is in the unit its
label shows: cutoffs in Hz, gains in 1/s, the controller period in ms, tilt limits in deg and deg/s.

Cutoffs and the CLIK gains are number boxes, not sliders: viser's slider pairs its track with a box that types
the *slider's* value and clamps it silently on blur, so a log-scale slider would show log10 in its box and an
out-of-range value would be clamped without a word. A number box has no client-side bounds here; the server
checks the range (:meth:`Binding.refusal`) and refuses out-of-range input in words, naming the label.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser
import viser.uplot

from app.number_field import NumberField

Path = tuple[str, ...]
State = dict[str, Any]

MODES = {"accelerometer": "accel", "gyroscope": "gyro"}
VARIANTS = {"quaternion": "quaternion", "manipulability-optimised": "manipulability"}
APPLY_HINT = "Enter or leaving the box applies it"
COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f")
GAIN_MARGIN = 0.99
"""Kp × period and Ko × period must stay below 1 (discrete CLIK stability); the box allows up to 0.99."""


def _identity(value: Any) -> Any:
    return value


def fmt(value: float, digits: int = 3) -> str:
    """The one number format of the workbench: ``digits`` significant digits, never an exponent
    (1283 → "1,300" with 2 digits, 0.0575 → "0.058", 2699.2 → "2,700" with 2 digits)."""
    if value is None or not math.isfinite(value):
        return "–"
    if value == 0:
        return "0"
    magnitude = math.floor(math.log10(abs(value)))
    decimals = digits - 1 - magnitude
    rounded = round(value, decimals)
    if rounded != 0 and math.floor(math.log10(abs(rounded))) > magnitude:  # 9.96 → 10.0: one decimal fewer
        decimals -= 1
    text = f"{rounded:,.{max(decimals, 0)}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return text


SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def eng(value: float | None, digits: int = 3) -> str:
    """Engineering notation where :func:`fmt` would print a row of zeros: 7.18e-9 → "7.18 × 10⁻⁹" (exponent a
    multiple of 3); values from 0.001 to 99,999 as :func:`fmt` prints them."""
    if value is None or not math.isfinite(value):
        return "–"
    if value == 0 or 1e-3 <= abs(value) < 1e5:
        return fmt(value, digits)
    exponent = 3 * math.floor(math.log10(abs(value)) / 3)
    mantissa = value / 10.0**exponent
    if abs(float(f"{mantissa:.{digits}g}")) >= 1000:  # 999.96e-9 rounds to 1000: the next exponent
        exponent += 3
        mantissa /= 1000.0
    return f"{fmt(mantissa, digits)} × 10{str(exponent).translate(SUPERSCRIPT)}"


@dataclass
class Binding:
    """A GUI input bound to one parameter.

    ``label`` and ``unit`` are what the screen shows (used in every message about this control); ``limits``
    gives the valid range of the *shown* value, possibly from the whole state (the Kp range follows the
    controller period), with ``why`` saying where a state-dependent limit comes from.
    """

    path: Path
    handle: viser.GuiInputHandle[Any]
    to_ui: Callable[[Any], Any] = _identity
    from_ui: Callable[[Any], Any] = _identity
    describe: Callable[[Any], str] | None = None
    label: str = ""
    unit: str = ""
    limits: Callable[[State], tuple[float, float]] | None = None
    why: Callable[[State], str] | None = None

    def refusal(self, value: Any, state: State) -> str | None:
        """Why the shown ``value`` cannot be used (in the screen's words), or None if it is in range."""
        if self.limits is None:
            return None
        low, high = self.limits(state)
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            unit = f" {self.unit}" if self.unit else ""
            what = "a whole number" if getattr(self.handle, "integer", False) else "a number"
            return f"{self.label}: “{value}” is not {what}; type {what} in {fmt(low, 4)}–{fmt(high, 4)}{unit}"
        if not math.isfinite(float(value)) or not low <= float(value) <= high:
            unit = f" {self.unit}" if self.unit else ""
            reason = f" ({self.why(state)})" if self.why is not None else ""
            return (f"{self.label} {fmt(float(value), 4)}{unit} is outside {fmt(low, 4)}–{fmt(high, 4)}{unit}"
                    f"{reason}; not applied — type a value in that range")
        return None


def _by_value(mapping: dict[str, str]) -> tuple[Callable[[Any], Any], Callable[[Any], Any]]:
    inverse = {v: k for k, v in mapping.items()}
    return (lambda value: inverse[value]), (lambda label: mapping[label])


def _fixed(low: float, high: float) -> Callable[[State], tuple[float, float]]:
    return lambda _state: (low, high)


def hz_number(gui: viser.GuiApi, path: Path, title: str, value: float, low_hz: float, high_hz: float,
              step: float = 0.01, hint: str = "") -> Binding:
    """A cutoff frequency typed in Hz (refused in words outside ``low_hz``–``high_hz``)."""
    label = f"{title} (Hz)"
    handle = NumberField(gui, label, float(value),
                         hint=f"{hint}{' ' if hint else ''}Hz, {low_hz:g}–{high_hz:g}; {APPLY_HINT}")
    return Binding(path, handle, to_ui=float, from_ui=float, label=title, unit="Hz",
                   limits=_fixed(low_hz, high_hz))


def slider(gui: viser.GuiApi, path: Path, label: str, low: float, high: float, step: float, value: float,
           unit: str = "", hint: str | None = None, integer: bool = False) -> Binding:
    """A bounded number typed in the unit of its label (checked against its ends ``low``–``high``; it was a
    slider, whose box cut typed values to ``step``'s decimals: see :mod:`app.number_field`). ``step`` is kept
    for the callers and no longer used."""
    convert = int if integer else float
    del step
    bounds = f"{fmt(low, 4)}–{fmt(high, 4)}{f' {unit}' if unit else ''}"
    handle = NumberField(gui, f"{label}{f' ({unit})' if unit else ''}", convert(value), integer=integer,
                         hint=f"{hint + '; ' if hint else ''}{bounds}; {APPLY_HINT}")
    return Binding(path, handle, to_ui=convert, from_ui=convert, label=label, unit=unit, limits=_fixed(low, high))


def filter_block(gui: viser.GuiApi, key: str, title: str, block: dict[str, Any],
                 folders: dict[str, Any] | None = None) -> list[Binding]:
    """Order, cutoff, damping and gain of one washout filter block."""
    path = ("accel_washout", key)
    folder = gui.add_folder(title, expand_by_default=key == "translation_x")
    if folders is not None:
        folders[key] = folder
    with folder:
        order = slider(gui, (*path, "order"), f"{title.split(' (')[0]} order", 1, 3, 1, int(block["order"]),
                       hint="filter order 1–3 (3 = first-order × second-order section)", integer=True)
        order.handle.label = "order"
        cutoff = hz_number(gui, (*path, "cutoff_hz"), f"{title.split(' (')[0]} cutoff", block["cutoff_hz"],
                           0.01, 20.0, hint="corner frequency of this block;")
        cutoff.handle.label = "cutoff (Hz)"
        damping = slider(gui, (*path, "damping"), f"{title.split(' (')[0]} damping ζ", 0.1, 3.0, 0.05,
                         float(block["damping"]), hint="damping ratio of the second-order section (unused for order 1)")
        damping.handle.label = "damping ζ (–)"
        gain = slider(gui, (*path, "gain"), f"{title.split(' (')[0]} gain K", 0.0, 2.0, 0.05, float(block["gain"]))
        gain.handle.label = "gain K (–)"
    return [order, cutoff, damping, gain]


def _optional_deg(value: float | None) -> float:
    return 0.0 if value is None else round(math.degrees(value), 1)


def _deg_or_none(value: float) -> float | None:
    return None if value <= 0 else math.radians(value)


def washout_panel(gui: viser.GuiApi, washout: dict[str, Any], folders: dict[str, Any] | None = None) -> list[Binding]:
    """Every accel-mode washout parameter: five filter blocks, drift compensation, split, tilt limits.

    ``folders`` (if given) receives the folder handles by block key, plus ``"drift"``, so that the app can hide
    what the current mode and split do not use."""
    bindings: list[Binding] = []
    for key, title in (("translation_x", "Translation x (high-pass)"), ("translation_y", "Translation y (high-pass)"),
                       ("translation_z", "Translation z (high-pass)"), ("tilt_x", "Tilt x (low-pass, classical)"),
                       ("tilt_y", "Tilt y (low-pass, classical)")):
        bindings += filter_block(gui, key, title, washout[key], folders)
    folder = gui.add_folder("Drift compensation & tilt", expand_by_default=False)
    if folders is not None:
        folders["drift"] = folder
    with folder:
        split = gui.add_dropdown("split", ("complementary", "classical"), initial_value=washout["split"],
                                 hint="complementary: tilt carries exactly what translation does not; "
                                      "classical: tilt is the Tilt x/y low-pass")
        bindings.append(Binding(("accel_washout", "split"), split, label="split"))
        rolloff = gui.add_dropdown("tilt roll-off (complementary)", ("1/f²", "1/f"),
                                   initial_value="1/f²" if washout["tilt_rolloff"] == 2 else "1/f",
                                   hint="1/f²: a lead zero in the translation high-pass keeps vibration off the tilt")
        bindings.append(Binding(("accel_washout", "tilt_rolloff"), rolloff,
                                to_ui=lambda order: "1/f²" if order == 2 else "1/f",
                                from_ui=lambda label: 2 if label == "1/f²" else 1, label="tilt roll-off"))
        bindings.append(hz_number(gui, ("accel_washout", "drift_cutoff_hz"), "drift cutoff",
                                  washout["drift_cutoff_hz"], low_hz=0.01, high_hz=2.0,
                                  hint="corner of the drift compensator;"))
        bindings.append(slider(gui, ("accel_washout", "drift_damping"), "drift damping ζ_d", 0.1, 3.0, 0.05,
                               float(washout["drift_damping"]), unit="–"))
        rate = slider(gui, ("accel_washout", "tilt_rate_limit"), "tilt rate limit", 0.0, 30.0, 0.1,
                      _optional_deg(washout["tilt_rate_limit"]), unit="deg/s", hint="0 = no limit")
        rate.to_ui, rate.from_ui = _optional_deg, _deg_or_none
        rate.handle.label = "tilt rate limit (deg/s, 0 = off)"
        angle = slider(gui, ("accel_washout", "tilt_angle_limit"), "tilt angle limit", 0.0, 28.6, 0.1,
                       _optional_deg(washout["tilt_angle_limit"]), unit="deg", hint="0 = no limit")
        angle.to_ui, angle.from_ui = _optional_deg, _deg_or_none
        angle.handle.label = "tilt angle limit (deg, 0 = off)"
        bindings += [rate, angle]
    return bindings


def max_gain(state: State) -> float:
    """The largest Kp or Ko (1/s) the controller period allows: gain × period ≤ :data:`GAIN_MARGIN`."""
    return math.floor(GAIN_MARGIN / float(state["clik"]["period"]))


def _gain_limits(state: State) -> tuple[float, float]:
    return 0.1, float(min(5000.0, max_gain(state)))


def _gain_why(state: State) -> str:
    return f"gain × controller period must stay below 1; at {fmt(1000 * state['clik']['period'])} ms the limit is " \
           f"{max_gain(state):g} 1/s"


def gain_hint(state: State) -> str:
    return f"valid 0.1–{max_gain(state):g} 1/s at the current controller period ({_gain_why(state)})"


def clik_panel(gui: viser.GuiApi, clik: dict[str, Any], folders: dict[str, Any] | None = None) -> list[Binding]:
    """CLIK variant, gains and controller period. The Kp/Ko range follows the period (gain × period < 1)."""
    to_ui, from_ui = _by_value(VARIANTS)
    state = {"clik": clik}
    folder = gui.add_folder("CLIK", expand_by_default=False)
    if folders is not None:
        folders["clik"] = folder
    with folder:
        variant = gui.add_dropdown("variant", tuple(VARIANTS), initial_value=to_ui(clik["variant"]))
        kp = NumberField(gui, "Kp position gain (1/s)", float(clik["position_gain"]), hint=gain_hint(state))
        ko = NumberField(gui, "Ko orientation gain (1/s)", float(clik["orientation_gain"]), hint=gain_hint(state))
        k = slider(gui, ("clik", "damping"), "damping k", 0.0, 0.05, 0.0005, float(clik["damping"]), unit="–",
                   hint="damping of the pseudo-inverse Jᵀ(JJᵀ + k²I)⁻¹")
        k0 = slider(gui, ("clik", "null_space_gain"), "null-space gain k0", 0.0, 10.0, 0.1,
                    float(clik["null_space_gain"]), unit="rad/s per unit of ∇w",
                    hint="manipulability gradient gain (manipulability-optimised variant only)")
        yaw_return = slider(gui, ("clik", "yaw_return_gain"), "yaw return gain kψ", 0.0, 100.0, 0.5,
                            float(clik["yaw_return_gain"]), unit="1/s",
                            hint="accel mode, manipulability variant: keeps the free yaw near 0")
        position_return = slider(gui, ("clik", "position_return_gain"), "position return gain", 0.0, 100.0, 0.5,
                                 float(clik["position_return_gain"]), unit="1/s",
                                 hint="gyro mode, manipulability variant: keeps the free position near P(0)")
        drift = slider(gui, ("clik", "drift_speed"), "joint drift", 0.0, 10.0, 0.5,
                       float(clik["drift_speed"]) * 1000.0, unit="mrad/s",
                       hint="gyro mode, manipulability variant: the joints of each parallel-axis group drift in the "
                            "null space (the wrist pitch at twice this speed) so they never reverse (friction); "
                            "0 = off")
        drift.to_ui, drift.from_ui = (lambda s: round(s * 1000.0, 2)), (lambda mrad: mrad / 1000.0)
        feedforward = gui.add_dropdown("feed-forward", ("step", "instant"), initial_value=clik["feedforward"],
                                       hint="step: exact reference increment per period; instant: eq. 3 as written")
        period = slider(gui, ("clik", "period"), "controller period", 0.5, 20.0, 0.5, float(clik["period"]) * 1000.0,
                        unit="ms", hint="the Kp and Ko ranges follow it (gain × period < 1)")
        period.to_ui, period.from_ui = (lambda s: round(s * 1000.0, 1)), (lambda ms: ms / 1000.0)
    return [
        yaw_return,
        position_return,
        drift,
        Binding(("clik", "feedforward"), feedforward, label="feed-forward"),
        Binding(("clik", "variant"), variant, to_ui, from_ui, label="variant"),
        Binding(("clik", "position_gain"), kp, to_ui=float, from_ui=float, label="Kp position gain", unit="1/s",
                limits=_gain_limits, why=_gain_why),
        Binding(("clik", "orientation_gain"), ko, to_ui=float, from_ui=float, label="Ko orientation gain",
                unit="1/s", limits=_gain_limits, why=_gain_why),
        k,
        k0,
        period,
    ]


def setup_panel(
    gui: viser.GuiApi, params: dict[str, Any], scenario_options: tuple[str, ...], robots: tuple[str, ...],
    folders: dict[str, Any] | None = None,
) -> tuple[list[Binding], viser.GuiUploadButtonHandle]:
    """Scenario (built-in or uploaded CSV), run length, mode, robot; gyro integration in its own folder."""
    mode_to_ui, mode_from_ui = _by_value(MODES)
    setup = gui.add_folder("Scenario & mode")
    if folders is not None:
        folders["setup"] = setup  # panels in their own modules add to it (app/room_panel.py)
    with setup:
        scenario = gui.add_dropdown("scenario", scenario_options, initial_value=params["scenario"]["name"])
        upload = gui.add_upload_button("Upload CSV (t,fx,fy,fz,wx,wy,wz)", icon=viser.Icon.UPLOAD, mime_type=".csv")
        duration = NumberField(gui, "duration (s, 0 = whole run)", float(params["scenario"]["duration"] or 0.0),
                               hint=f"built-in runs only, 0–86400 s; a CSV plays whole; {APPLY_HINT}")
        mode = gui.add_dropdown("mode", tuple(MODES), initial_value=mode_to_ui(params["mode"]))
        robot = gui.add_dropdown("robot", robots, initial_value=params["robot"]["name"])
        strict = gui.add_checkbox("strict limits", bool(params["robot"].get("strict_limits", False)),
                                  hint="every estimated joint limit hard (CLIK, verdict, program checker, tuner); "
                                  "off: estimates warn, published limits fail")
    gyro = gui.add_folder("Gyro washout", expand_by_default=False)
    if folders is not None:
        folders["gyro"] = gyro
    with gyro:
        integration = gui.add_dropdown("gyro integration", ("so3", "euler"),
                                       initial_value=params["gyro_washout"]["integration"],
                                       hint="so3: exponential map; euler: Euler rates as in the paper")
    bindings = [
        Binding(("scenario", "name"), scenario, label="scenario"),
        Binding(("scenario", "duration"), duration, to_ui=lambda d: float(d or 0.0),
                from_ui=lambda d: None if d <= 0 else float(d), label="duration", unit="s",
                limits=_fixed(0.0, 86400.0)),
        Binding(("mode",), mode, mode_to_ui, mode_from_ui, label="mode"),
        Binding(("robot", "name"), robot, label="robot"),
        Binding(("robot", "strict_limits"), strict, to_ui=bool, from_ui=bool, label="strict limits"),
        Binding(("gyro_washout", "integration"), integration, label="gyro integration"),
    ]
    return bindings, upload


def uplot(gui: viser.GuiApi, title: str, labels: tuple[str, ...], *, log_x: bool = False,
          height: int = 220, x_label: str | None = None, y_label: str = "",
          sync: str | None = None) -> viser.GuiUplotHandle:
    """An empty uPlot chart with one series per label (the first is x), axis titles with units. The legend lists
    the series by name (not the hovered values, which read "--" until hovered); charts with the same ``sync``
    key share their cursor and their drag-zoom of the x axis (uPlot ``cursor.sync`` publishes the drag's mouse-up
    to the group, and each chart zooms its own x scale to the same values); the cursor's height follows by
    relative position (``scales: [x, null]``), since the charts of a group have different y units."""
    data = tuple(np.array([1.0, 2.0]) for _ in labels)
    cursor: dict[str, Any] = {"drag": {"x": True, "y": True, "uni": 20}}
    if sync is not None:
        cursor["sync"] = {"key": sync, "setSeries": True, "scales": ("x", None)}
    return gui.add_uplot(
        data, series_config(labels), title=title, height=height,
        scales={"x": {"time": False, "distr": 3} if log_x else {"time": False}},
        axes=axes_config(x_label or labels[0], y_label),
        cursor=cursor,  # type: ignore[arg-type]
        legend={"live": False},
    )


def scales_config(y_range: tuple[float, float] | None = None, *, log_x: bool = False) -> dict[str, Any]:
    """uPlot scales: linear or log x; a fixed y range when given (see :func:`app.plots.y_range`)."""
    scales: dict[str, Any] = {"x": {"time": False, "distr": 3} if log_x else {"time": False}}
    if y_range is not None:
        scales["y"] = {"auto": False, "range": (float(y_range[0]), float(y_range[1]))}
    return scales


def steady_range(shown: tuple[float, float] | None, wanted: tuple[float, float],
                 fill: float = 0.5) -> tuple[float, float]:
    """The y range to draw: the one ``shown`` while ``wanted`` (the new data's, padded) lies inside it and spans at
    least ``fill`` of it, else ``wanted``. A range that moves with every small change makes the page rebuild the
    chart (issue 19 item 2: a changed ``scales`` option is a new uPlot in viser's client, an unchanged one is only
    new data); a trace that outgrows its range, or shrinks to under half of it, still gets a new one."""
    if shown is None:
        return wanted
    low, high = shown
    if low <= wanted[0] and wanted[1] <= high and wanted[1] - wanted[0] >= fill * (high - low):
        return shown
    return wanted


def shown_y_range(handle: viser.GuiUplotHandle, scale: str = "y") -> tuple[float, float] | None:
    """The fixed range of ``scale`` that ``handle`` shows now (None if it has none)."""
    scales = handle.scales or {}
    config = scales.get(scale) or {}
    found = config.get("range") if isinstance(config, dict) else None
    return None if found is None else (float(found[0]), float(found[1]))


def assign_changed(handle: viser.GuiUplotHandle, **options: Any) -> None:
    """Set a chart's options (``series``, ``scales``, ``axes``…) only where they differ from what it shows: viser
    re-sends an unhashable option (a dict) on every assignment, equal or not, and the page rebuilds the chart for
    each (issue 19 item 2)."""
    for name, value in options.items():
        if getattr(handle, name) != value:
            setattr(handle, name, value)


def axes_config(x_label: str, y_label: str) -> tuple[viser.uplot.Axis, viser.uplot.Axis]:
    """x and y axes with their titles (units in the titles)."""
    return (viser.uplot.Axis(label=x_label), viser.uplot.Axis(label=y_label, size=60))


def series_config(labels: tuple[str, ...], dashed: tuple[str, ...] = ()) -> tuple[viser.uplot.Series, ...]:
    """uPlot series: x first, then one coloured line per label. Reference traces are drawn wider and under the
    others; series whose label starts with one of ``dashed`` are dashed (limits, markers)."""
    out = [viser.uplot.Series(label=labels[0])]
    for i, label in enumerate(labels[1:]):
        kwargs: dict[str, Any] = {"label": label, "stroke": COLORS[i % len(COLORS)], "width": 1.25}
        if label.startswith("reference"):
            kwargs.update(stroke="#9a9a9a", width=3.0)
        if any(label.startswith(prefix) for prefix in dashed):
            kwargs.update(stroke="#555555", dash=(6.0, 4.0), width=1.0)
        out.append(viser.uplot.Series(**kwargs))
    return tuple(out)
