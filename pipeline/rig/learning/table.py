"""The rig loop's iteration table: one set of rows for the CLI (``workbench iterate``) and the Rig loop tab.

One row per iteration of a report written by :func:`pipeline.rig.learning.iterate.iterate` (``loop.iterations``).
The joint error and the update are single numbers over the six joints, by one definition stated in the header:

    joint error = √(Σ_j RMS_t(e_j)²)  (mrad),  e_j = ideal q_j − measured q_j,

i.e. the RMS over time of the Euclidean norm of the joint-error vector (root-sum-square over the joints of each
joint's RMS); the update is the same norm of u_{k+1} − u_k. The judged channels follow: NRMSE (no time shift, the
verdict's figure) and energetic coherence 0.2–10 Hz of ``meas_*`` against the reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

DEFINITION = ("joint error and update (mrad): √(Σ_j RMS_j²) over the joints, the RMS over time of the joint-vector "
              "norm; NRMSE without time shift and energetic coherence 0.2–10 Hz of the measured IMU (the meas "
              "columns) against the reference")
"""The line under the table that says how its figures are made (see the module docstring)."""


@dataclass(frozen=True)
class IterationTable:
    """Header and rows of the iteration table (text cells), and the verdict line under it."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    definition: str
    verdict: str
    failures: tuple[str, ...]
    warnings: tuple[str, ...]

    def text(self) -> str:
        """Plain text for a terminal: cells joined by " | ", then the verdict, failures and warnings."""
        lines = [" | ".join(self.header), *(" | ".join(row) for row in self.rows), self.definition, self.verdict]
        lines += [f"  fail: {text}" for text in self.failures]
        lines += [f"  warning: {text}" for text in self.warnings]
        return "\n".join(lines)

    def markdown(self) -> str:
        """A markdown table, then the verdict in bold (the tab lists failures and warnings elsewhere)."""
        lines = ["| " + " | ".join(self.header) + " |", "|" + "---|" * len(self.header)]
        lines += ["| " + " | ".join(row) + " |" for row in self.rows]
        passed, _, basis = self.verdict.partition(" ")
        return "\n".join([*lines, "", self.definition, "", f"**{passed}** — {basis}"])


def joint_norm(per_joint: list[float]) -> float:
    """√(Σ_j x_j²) of per-joint RMS figures (rad): the RMS over time of the vector norm."""
    return math.sqrt(sum(float(x) ** 2 for x in per_joint))


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.2f} %"


def _coherence(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f}"


def iteration_table(report: dict) -> IterationTable:
    """The :class:`IterationTable` of a report written by ``iterate`` (a report without a loop gives no rows)."""
    loop = report.get("loop", {})
    judged = list(report.get("metrics", {}).get("judged_channels", []))
    header = ("iter", "offset (ms)", "Q cutoff (Hz)", "joint error (mrad)", "update (mrad)",
              *(f"{c} NRMSE" for c in judged), *(f"{c} coh." for c in judged))
    rows = []
    for entry in loop.get("iterations", []):
        cells = [str(entry["iteration"]), f"{1000 * entry['offset_s']:+.2f}", f"{entry['q_cutoff_hz']:.1f}",
                 f"{1000 * joint_norm(entry['joint_rms_error_rad']):.4f}",
                 f"{1000 * joint_norm(entry['update_rms_rad']):.4f}"]
        cells += [_percent(entry["channels"][c]["nrmse"]) for c in judged]
        cells += [_coherence(entry["channels"][c]["energetic_coherence"]) for c in judged]
        rows.append(tuple(cells))
    verdict = report.get("verdict", {})
    basis = report.get("verdict_basis", {}).get("text", "")
    return IterationTable(header, tuple(rows), DEFINITION, f"{'PASS' if verdict.get('passed') else 'FAIL'} {basis}",
                          tuple(verdict.get("failures", ())), tuple(verdict.get("warnings", ())))
