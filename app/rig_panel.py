"""The rig panel (Tune tab): which tracking model the real arm follows, its delay and per-joint dynamics, the
payload on the flange and the pre-compensation — every control a :class:`~app.panels.Binding` on ``params.rig``
(:mod:`pipeline.rig.params`), so sessions save and load them like any other parameter.

Units on screen: the delay in ms, natural frequencies and the cutoff in Hz, damping ratios without unit, the
payload mass in kg and its centre of mass in mm (in the sensor frame S). Out-of-range input is refused in words
(the Binding's range), never clamped.

What a control does depends on the model (issue 14 point 5), and the panel shows only what the model uses:

- ``robot default``: the per-robot estimate of :mod:`pipeline.rig.defaults`, shown in words with its source;
  the typed delay and dynamics are hidden (they are not used);
- ``second order``: the typed delay and dynamics (one value for all joints, per-joint overrides in a folder);
- ``ideal``: the arm moves as commanded; delay, dynamics and pre-compensation are hidden (the payload still
  counts for the torques).

The pre-compensation cutoff is disabled, with the reason, while pre-compensation is off.

Per-joint values are bound with an integer index as the last element of their path
(``("rig", "natural_frequency", 2)``): the state dictionary holds lists there, so the workbench's ``_get`` and
``_set`` reach the element, and each joint's box has its own path for its own refusal.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import viser

from app import panels, rig_plots
from app.number_field import NumberField
from app.panels import APPLY_HINT, Binding, fmt, hz_number
from app.plots import y_range
from pipeline.kinematics.robots import robot_spec
from pipeline.rig.defaults import default_model, lag_group_delay

MODELS = {
    "robot default (estimate)": "robot_default",
    "second order (typed below)": "second_order",
    "ideal (moves exactly as commanded)": "ideal",
}
JOINTS = 6
"""params.rig holds six joints' dynamics (every shipped robot has six joints)."""
GREY = "#8a8a8a"


def _grey(text: str) -> str:
    return f'<span style="color:{GREY}">{text}</span>'


def _fixed(low: float, high: float) -> Callable[[dict[str, Any]], tuple[float, float]]:
    return lambda _state: (low, high)


def _number(gui: viser.GuiApi, path: tuple[Any, ...], label: str, unit: str, value: float, low: float, high: float,
            step: float, hint: str, to_ui: Callable[[Any], Any] = float,
            from_ui: Callable[[Any], Any] = float) -> Binding:
    """A number box typed in ``unit`` (refused in words outside ``low``–``high``)."""
    shown = f"{label} ({unit})" if unit else label
    del step  # typed, not stepped (app/number_field.py)
    handle = NumberField(gui, shown, float(value),
                         hint=f"{hint} {unit or 'value'} {fmt(low, 4)}–{fmt(high, 4)}; {APPLY_HINT}".strip())
    return Binding(path, handle, to_ui=to_ui, from_ui=from_ui, label=label, unit=unit, limits=_fixed(low, high))


def _ms(seconds: float) -> float:
    return round(1000.0 * float(seconds), 3)


def _mm(metres: float) -> float:
    return round(1000.0 * float(metres), 2)


def _total_latency(delay: float, frequency: tuple[float, ...], damping: tuple[float, ...], period: float) -> float:
    """Transport delay + the slowest joint's low-frequency lag 2ζ/ω_n + half a controller period for the
    command's hold (s): what a cross-correlation sees (pipeline.rig.tracking.model_latency)."""
    return delay + max(lag_group_delay(f, z) for f, z in zip(frequency, damping, strict=True)) + 0.5 * period


def _dynamics_text(frequency: tuple[float, ...], damping: tuple[float, ...]) -> str:
    if len(set(frequency)) == 1 and len(set(damping)) == 1:
        return f"{fmt(frequency[0])} Hz / ζ {fmt(damping[0])} on every joint"
    return ", ".join(f"j{j + 1} {fmt(f)} Hz/ζ {fmt(z)}" for j, (f, z) in enumerate(zip(frequency, damping,
                                                                                           strict=True)))


def describe_rig(state: dict[str, Any]) -> str:
    """What the chosen model does, in words (the robot default's values and source included)."""
    rig = state["rig"]
    model = rig["model"]
    if model == "ideal":
        return ("**ideal rig**: the arm moves exactly as commanded — no delay, no lag. Delay, dynamics and "
                "pre-compensation do not apply (hidden); the payload still counts for the torques.")
    if model == "robot_default":
        name = state["robot"]["name"]
        choice = default_model(name)
        tracking = choice.model
        assert tracking is not None
        title = robot_spec(name).title
        latency = _total_latency(tracking.delay, tracking.natural_frequency, tracking.damping,
                                 float(state["clik"]["period"]))
        text = (f"**robot default for the {title}**: transport delay {fmt(1000 * tracking.delay)} ms, "
                f"{_dynamics_text(tracking.natural_frequency, tracking.damping)} (≈ {fmt(1000 * latency, 2)} ms "
                f"latency in all). Source: {choice.source}.")
        if choice.warning:
            text += f" **{choice.warning}**"
        return text + "  \n" + _grey("The typed delay and dynamics are not used (hidden): choose “second order” "
                                     "to type your own, e.g. identified on the real arm (README → Rig identification).")
    frequency, damping = tuple(rig["natural_frequency"]), tuple(rig["damping"])
    latency = _total_latency(float(rig["delay"]), frequency, damping, float(state["clik"]["period"]))
    return (f"**second order, typed**: transport delay {fmt(1000 * float(rig['delay']))} ms, "
            f"{_dynamics_text(frequency, damping)} (≈ {fmt(1000 * latency, 2)} ms latency in all).  \n"
            + _grey("Identify them on the real arm: excitation run, then identification (README → Rig "
                    "identification)."))


def describe_precompensation(state: dict[str, Any]) -> str:
    rig = state["rig"]
    if rig["model"] == "ideal":
        return ""
    if not rig["precompensation"]:
        return _grey("pre-compensation off: the ideal joint trajectory is sent as it is, so the sensor reads it "
                     "late and lagged; the cutoff does nothing (disabled).")
    return _grey(f"pre-compensation on: the command is the model's inverse (delay advanced, lag inverted) up to "
                 f"{fmt(2 / 3 * float(rig['precompensation_cutoff']))} Hz, tapered to no correction at the cutoff; "
                 "every joint limit is checked on this command.")


def describe_inertia(state: dict[str, Any]) -> str:
    ixx, iyy, izz = (fmt(v, 2) for v in state["rig"]["payload"]["inertia"][:3])
    return _grey(f"inertia about its centre of mass (S axes): Ixx {ixx}, Iyy {iyy}, Izz {izz} kg·m² — edit it in a "
                 "session file (rig.payload.inertia).")


@dataclass
class RigPanel:
    """The rig panel's controls; :meth:`update` shows what the chosen model uses and mirrors per-joint values."""

    bindings: list[Binding]
    model_md: viser.GuiMarkdownHandle
    precompensation_md: viser.GuiMarkdownHandle
    typed: list[Binding] = field(default_factory=list)  # used by the second-order model only
    per_joint: list[Binding] = field(default_factory=list)  # also mirrored when "all joints" changes
    per_joint_folder: Any = None
    precompensation: Binding | None = None
    cutoff: Binding | None = None
    start_button: Any = None  # "start from the robot default" (second-order model only)
    payload_md: Any = None  # the payload inertia, in words
    _state: dict[str, Any] | None = None  # the state last shown (for the button)

    def start_from_default(self) -> None:
        """Type the current robot's default delay and dynamics into the boxes (each box's own callback applies
        it, so the usual checks and the recompute follow)."""
        if self._state is None:
            return
        tracking = default_model(self._state["robot"]["name"]).model
        assert tracking is not None
        delay, frequency, damping = self.typed[:3]
        delay.handle.value = delay.to_ui(tracking.delay)
        frequency.handle.value = float(tracking.natural_frequency[0])
        damping.handle.value = float(tracking.damping[0])

    def update(self, state: dict[str, Any], refused: dict[Any, str],
               quiet: Callable[[], contextlib.AbstractContextManager[None]]) -> None:
        """Visibility and descriptions for the current state; per-joint and "all joints" boxes mirror the state
        (except a box whose typed value is refused: it keeps what the user typed). A refused value in a box the
        chosen model hides is dropped (the box shows the stored value again): nothing hidden blocks a recompute."""
        self._state = state
        model = state["rig"]["model"]
        typed = model == "second_order"
        self.start_button.visible = typed
        compensating = model != "ideal" and bool(state["rig"]["precompensation"])
        unused = ([] if typed else self.typed) + ([] if compensating else [self.cutoff])
        for binding in unused:
            refused.pop(binding.path, None)
        for binding in self.typed:
            binding.handle.visible = typed
        self.per_joint_folder.visible = typed
        for binding in (self.precompensation, self.cutoff):
            binding.handle.visible = model != "ideal"
        self.cutoff.handle.disabled = not compensating
        self.model_md.content = describe_rig(state)
        self.precompensation_md.content = describe_precompensation(state)
        self.payload_md.content = describe_inertia(state)
        with quiet():
            for binding in [*self.typed, self.cutoff]:
                if binding.path in refused:
                    continue
                value = binding.to_ui(_get(state, binding.path))
                if binding.handle.value != value:
                    binding.handle.value = value

def _get(data: Any, path: tuple[Any, ...]) -> Any:
    for key in path:
        data = data[key]
    return data


def _first(values: list[float]) -> float:
    return float(values[0])


def rig_panel(gui: viser.GuiApi, state: dict[str, Any]) -> RigPanel:
    """Build the "Rig (real robot)" folder from the state dictionary (``params_to_dict``)."""
    rig = state["rig"]
    inverse = {v: k for k, v in MODELS.items()}
    bindings: list[Binding] = []
    with gui.add_folder("Rig (real robot)", expand_by_default=False):
        gui.add_markdown(_grey("How the real arm follows its command; the verdict is judged on what the sensor "
                               "reads there (Plots: on rig vs ideal vs reference, torques, rig Bode)."))
        model = gui.add_dropdown("rig model", tuple(MODELS), initial_value=inverse[rig["model"]],
                                 hint="robot default: per-robot estimate; second order: the values typed below; "
                                      "ideal: no delay, no lag")
        bindings.append(Binding(("rig", "model"), model, to_ui=lambda v: inverse[v],
                                from_ui=lambda label: MODELS[label], label="rig model"))
        model_md = gui.add_markdown("")
        delay = _number(gui, ("rig", "delay"), "transport delay", "ms", _ms(rig["delay"]), 0.0, 1000.0, 0.5,
                        "dead time between command and motion;", to_ui=_ms, from_ui=lambda ms: float(ms) / 1000.0)
        frequency = _number(gui, ("rig", "natural_frequency"), "natural frequency, all joints", "Hz",
                            _first(rig["natural_frequency"]), 0.1, 1000.0, 0.5,
                            "sets every joint's tracking bandwidth (overrides per joint below);", to_ui=_first,
                            from_ui=lambda hz: [float(hz)] * JOINTS)
        damping = _number(gui, ("rig", "damping"), "damping ζ, all joints", "", _first(rig["damping"]), 0.05, 10.0,
                          0.05, "sets every joint's damping ratio;", to_ui=_first,
                          from_ui=lambda z: [float(z)] * JOINTS)
        start = gui.add_button("start from the robot default", icon=viser.Icon.RESTORE,
                               hint="type the current robot's default delay and dynamics into the boxes above")
        typed = [delay, frequency, damping]
        per_joint: list[Binding] = []
        per_joint_folder = gui.add_folder("per-joint dynamics", expand_by_default=False)
        with per_joint_folder:
            for j in range(JOINTS):
                per_joint.append(_number(gui, ("rig", "natural_frequency", j), f"joint {j + 1} natural frequency",
                                         "Hz", rig["natural_frequency"][j], 0.1, 1000.0, 0.5, "this joint only;"))
                per_joint.append(_number(gui, ("rig", "damping", j), f"joint {j + 1} damping ζ", "",
                                         rig["damping"][j], 0.05, 10.0, 0.05, "this joint only;"))
        typed += per_joint
        precompensation = gui.add_checkbox("pre-compensation", bool(rig["precompensation"]),
                                           hint="send the model's band-limited inverse of the ideal joints "
                                                "(the run is offline, so it may look ahead)")
        precompensation_binding = Binding(("rig", "precompensation"), precompensation, to_ui=bool, from_ui=bool,
                                          label="pre-compensation")
        cutoff = hz_number(gui, ("rig", "precompensation_cutoff"), "pre-compensation cutoff",
                           rig["precompensation_cutoff"], 0.5, 1000.0, step=0.5,
                           hint="no correction above it, exact below 2/3 of it; below the controller Nyquist;")
        precompensation_md = gui.add_markdown("")
        payload = rig["payload"]
        with gui.add_folder("payload (sensor + bracket)", expand_by_default=False):
            mass = _number(gui, ("rig", "payload", "mass"), "payload mass", "kg", payload["mass"], 0.0, 100.0, 0.01,
                           "bolted to the flange;")
            com = [
                _number(gui, ("rig", "payload", "center_of_mass", i), f"payload centre of mass {axis}", "mm",
                        _mm(payload["center_of_mass"][i]), -1000.0, 1000.0, 1.0, f"in the sensor frame S, {axis};",
                        to_ui=_mm, from_ui=lambda mm: float(mm) / 1000.0)
                for i, axis in enumerate("xyz")
            ]
            payload_md = gui.add_markdown(describe_inertia(state))
    bindings += typed + [precompensation_binding, cutoff, mass, *com]
    panel = RigPanel(bindings, model_md, precompensation_md, typed=typed, per_joint=per_joint,
                    per_joint_folder=per_joint_folder, precompensation=precompensation_binding, cutoff=cutoff,
                    start_button=start, payload_md=payload_md)
    start.on_click(lambda _event: panel.start_from_default())
    return panel


class RigPlots:
    """The rig's plots: its Bode (model, pre-compensator, compensated chain for a chosen joint) right after the
    filters' Bode, and one torque plot per joint with its published limit."""

    def __init__(self, gui: viser.GuiApi, folders: dict[str, Any]) -> None:
        bode = folders.get("bode")
        self.result: Any = None
        self._torque_labels: dict[int, tuple[str, ...]] = {}
        self.bode_folder = gui.add_folder("Bode: rig model and pre-compensation", expand_by_default=False,
                                          order=None if bode is None else bode.order + 0.5)
        folders["rig_bode"] = self.bode_folder
        with self.bode_folder:
            self.bode_note = gui.add_markdown("")
            self.joint = gui.add_dropdown("joint", tuple(f"joint {j + 1}" for j in range(JOINTS)),
                                          initial_value="joint 1", hint="the joint whose tracking model is shown")
            self.bode_mag = panels.uplot(gui, "rig model and pre-compensation: gain", rig_plots.BODE_LABELS,
                                         log_x=True, x_label="frequency (Hz)", y_label="gain (dB)")
            self.bode_phase = panels.uplot(gui, "rig model and pre-compensation: phase", rig_plots.BODE_LABELS,
                                           log_x=True, x_label="frequency (Hz)", y_label="phase (deg)")
        self.torque_folder = gui.add_folder("Torques vs limits (on the rig)", expand_by_default=False)
        folders["torques"] = self.torque_folder
        with self.torque_folder:
            self.torque_note = gui.add_markdown("")
            self.torque_plots = [
                panels.uplot(gui, f"joint {j + 1}", ("t (s)", "torque (N·m)"), height=180, x_label="time (s)",
                             y_label="torque (N·m)")
                for j in range(JOINTS)
            ]
        self.joint.on_update(lambda _event: self.update_bode())

    def update(self, result: Any) -> None:
        """New result: torque plots and the rig Bode."""
        self.update_torques(result)
        self.update_bode()

    def update_torques(self, result: Any) -> None:
        """New result: the torque plots (and the result :meth:`update_bode` draws)."""
        self.result = result
        rig = getattr(result, "rig", None)
        if rig is None:
            return
        torques = rig.torques
        t = result.clik.t
        self.torque_note.content = _grey(
            "solid = joint torque (arm + payload, inverse dynamics of the predicted motion), second colour = the "
            "payload's share; dashed = a published limit (none drawn where none is published: see each title). "
            f"Torque limits: {rig_plots.limit_source(torques)}.")
        for j, handle in enumerate(self.torque_plots):
            if j >= len(torques.joint_names):
                handle.visible = False
                continue
            data, labels = rig_plots.torque_data(t, torques, j)
            if self._torque_labels.get(j) != labels:
                handle.series = panels.series_config(labels, dashed=("limit", "payload limit"))
                self._torque_labels[j] = labels
            handle.title = rig_plots.torque_title(torques, j)
            handle.data = data

    def update_bode(self) -> None:
        """The rig's Bode of the result last given to :meth:`update_torques` (and the joint dropdown's options)."""
        result = self.result
        rig = None if result is None else getattr(result, "rig", None)
        if rig is None:
            return
        choices = tuple(f"joint {j + 1} ({name})" for j, name in enumerate(rig.torques.joint_names))
        if tuple(self.joint.options) != choices:
            index = list(self.joint.options).index(self.joint.value) if self.joint.value in self.joint.options else 0
            self.joint.options = choices
            self.joint.value = choices[min(index, len(choices) - 1)]
        if rig.model is None:
            self.bode_note.content = _grey("ideal rig: the arm follows the command exactly (0 dB, 0° at every "
                                           "frequency); choose a rig model in Tune → Rig to see its response.")
            self.bode_mag.visible = self.bode_phase.visible = False
            return
        options = list(self.joint.options)
        joint = options.index(self.joint.value) if self.joint.value in options else 0
        (gain, labels), (phase, _) = rig_plots.rig_bode_data(rig, result.params.clik.period, joint)
        pre = (f"pre-compensator C with cutoff {fmt(rig.precompensation_cutoff)} Hz (exact inverse below "
               f"{fmt(2 / 3 * rig.precompensation_cutoff)} Hz)" if rig.precompensated
               else "pre-compensation off (C = 1)")
        model = rig_plots.model_words(rig.model_name)
        self.bode_note.content = _grey(f"{model}: what the arm does to its command (delay + lag), the "
                                       f"{pre}, and the chain the sensor sees (0 dB / 0° = followed exactly).")
        self.bode_mag.visible = self.bode_phase.visible = True
        for handle, data in ((self.bode_mag, gain), (self.bode_phase, phase)):
            panels.assign_changed(handle, series=panels.series_config(labels), scales=panels.scales_config(
                panels.steady_range(panels.shown_y_range(handle), y_range(data)), log_x=True))
            handle.data = data
