"""Fair comparisons: several laws on one plant, one nominal model, one set of bounds.

:func:`compare` runs each controller on the same scenario (the bounds are estimated once and
shared), saves every result, and writes a metrics table (Markdown and CSV) and overlaid error and
torque figures.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import InvalidArgumentError
from ..files.outputs import atomic_write_text
from ..sim.build import build_run
from ..sim.results import SimulationResult
from ..sim.scenarios import default_controllers
from ..sim.spec import RunSpec, law_list
from ..viz.plotting import plot_comparison
from .tables import markdown_table, write_csv

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..viz.notebook import Playback

__all__ = ["Comparison", "compare", "metrics_rows", "realism_note", "COLUMNS", "CONDITIONS",
           "one_set_of_conditions", "conditions", "conditions_header", "condition_differences",
           "SIBLING_OF", "with_siblings", "siblings_for_the_target", "gains_text"]

#: the paper's constant-M0 baselines -> their siblings on the default law's chassis (issue 31)
SIBLING_OF = {"tsmc": "tsmc-metric", "ftsmc": "ftsmc-metric"}

COLUMNS = ("controller", "status", "verdict", "t(1e-1) [s]", "t(1e-2) [s]", "t(1e-3) [s]",
           "RMS after", "max after", "final ‖e‖", "peak τ / limit", "chattering [N m/s]",
           "saturated")


def _fmt_t(x: float) -> str:
    return "never" if not np.isfinite(x) else f"{x:.3f}"


def metrics_rows(results: Mapping[str, SimulationResult]) -> list[dict[str, str]]:
    """One row of formatted metrics per run, with its verdict (settled into its band by when,
    not settled, diverged: :meth:`~fixedtime_robot.sim.verdict.Verdict.short`).

    Args:
        results: label -> run.

    Returns:
        Rows keyed by :data:`COLUMNS`.
    """
    rows = []
    for label, r in results.items():
        m = r.metrics
        ratio = max(m.peak_torque_ratio) if m.peak_torque_ratio else 0.0
        rows.append({
            "controller": label, "status": r.status,
            "verdict": "" if r.verdict is None else r.verdict.short(),
            "t(1e-1) [s]": _fmt_t(m.settling[0.1]), "t(1e-2) [s]": _fmt_t(m.settling[0.01]),
            "t(1e-3) [s]": _fmt_t(m.settling[0.001]),
            "RMS after": f"{m.rms_after:.2e}", "max after": f"{m.max_after:.2e}",
            "final ‖e‖": f"{m.final_error:.2e}",
            "peak τ / limit": f"{ratio:.0%}" if ratio else
            "[" + ", ".join(f"{p:.3g}" for p in m.peak_torque) + "]",
            "chattering [N m/s]": f"{m.chattering:.4g}",
            "saturated": f"{m.saturated_fraction:.1%}",
        })
    return rows


def one_set_of_conditions(spec: RunSpec) -> RunSpec:
    """The spec every law of a ``compare`` or ``campaign`` runs: with a controller file and no
    realism given, the file's profile (its ``design["realism"]``, which ``simulate`` runs the
    file's law under by default) for every law, not for the file's law alone.

    A realism given (``"ideal"`` included) already applies to every law, and is kept.

    Args:
        spec: the comparison's run.

    Returns:
        The spec, its ``realism`` the one all the laws run under.
    """
    cf = spec.controller_file
    designed = (getattr(cf, "design", None) or {}).get("realism") if cf is not None else None
    if spec.realism is not None or not designed:
        return spec
    from ..sim.realism import resolve_realism

    return spec.replace(realism=resolve_realism(designed))


#: the conditions a comparison holds equal for every law, in the header's order
CONDITIONS = ("realism", "payload", "reference", "disturbance", "initial state")


def _realism_text(meta: Mapping[str, Any]) -> str:
    r = meta.get("realism")
    if not r:
        return "ideal"
    if "rows" in r:
        return "one per trajectory"
    from ..sim.realism import Realism

    return Realism.from_dict(r).describe()


def conditions(result: SimulationResult) -> dict[str, str]:
    """The conditions one run had, from what it recorded (its ``meta``): keyed by
    :data:`CONDITIONS`, each one line."""
    import json

    meta = result.meta
    r = meta.get("realism") or {}
    carried = float(r.get("payload", 0.0) or 0.0)
    where = r.get("payload_frame") or "the tool frame"
    rng = (meta.get("nominal") or {}).get("payload")
    payload = (f"{carried:g} kg at {where}" if carried else "none carried") + (
        f"; bounds over {rng.get('low', 0):g}-{rng.get('high', 0):g} kg" if rng else "")
    ref = meta.get("reference")
    dist = meta.get("disturbance")
    q0 = np.asarray(meta.get("q0", result.q[0] if len(result.q) else []), dtype=float)
    return {
        "realism": _realism_text(meta),
        "payload": payload,
        "reference": json.dumps(ref, sort_keys=True, default=str) if ref is not None else "-",
        "disturbance": "none" if dist is None else json.dumps(dist, sort_keys=True,
                                                              default=str),
        "initial state": "q0 = [" + ", ".join(f"{x:.6g}" for x in q0) + "], v0 = " + (
            "0" if not np.any(meta.get("v0", 0.0)) else
            "[" + ", ".join(f"{x:.6g}" for x in np.asarray(meta["v0"], float)) + "]"),
    }


def _common(results: Mapping[str, SimulationResult]) -> dict[str, str]:
    """Each condition's value shared by most of the laws (the first law's on a tie)."""
    from collections import Counter

    per = [conditions(r) for r in results.values()]
    return {k: Counter(c[k] for c in per).most_common(1)[0][0] for k in CONDITIONS} if per \
        else {}


def condition_differences(results: Mapping[str, SimulationResult]) -> dict[str, str]:
    """law -> how its conditions differ from the header's (only the laws that differ)."""
    common = _common(results)
    out = {}
    for label, r in results.items():
        c = conditions(r)
        diff = [f"{k}: {_short(k, c[k])}" for k in CONDITIONS if c[k] != common[k]]
        if diff:
            out[label] = "; ".join(diff)
    return out


def _short(key: str, value: str) -> str:
    return value if key not in ("reference", "disturbance") else \
        ("differs" if value not in ("-", "none") else value)


def conditions_header(results: Mapping[str, SimulationResult], *,
                      scenario: str | None = None, envelope: str | None = None) -> str:
    """The comparison's conditions, stated once: realism, payload, reference (the scenario's
    description), disturbance, initial state and envelope; and which laws, if any, ran
    otherwise (the table's ``conditions`` column says how)."""
    if not results:
        return ""
    common = _common(results)
    first = next(iter(results.values()))
    ref = first.meta.get("scenario_description") or scenario or "the scenario's"
    lines = [f"- realism: {common['realism']}", f"- payload: {common['payload']}",
             f"- reference: {ref}",
             "- disturbance: " + ("none" if common["disturbance"] == "none" else
                                  str(first.meta.get("disturbance", {}).get("type", "given"))),
             f"- initial state: {common['initial state']}",
             f"- envelope: {envelope or 'none (the torque limits alone)'}"]
    differ = condition_differences(results)
    tail = ("Every law ran under these conditions." if not differ else
            f"**Not every law ran under these conditions**: {', '.join(differ)} (the "
            "conditions column says how).")
    return "Conditions:\n\n" + "\n".join(lines) + f"\n\n{tail}\n\n"


def realism_note(results: Mapping[str, SimulationResult]) -> str:
    """A paragraph saying which realism the runs had (empty for the ideal simulator), or that
    they did not all have the same one."""
    first = next(iter(results.values()), None)
    if first is None:
        return ""
    if len({_realism_text(r.meta) for r in results.values()}) > 1:
        return ("Realism differs by law (the conditions column says which); every metric is "
                "on the true error q - q_d.\n\n")
    if "realism" not in first.meta:
        return ""
    from ..sim.realism import Realism

    r = first.meta["realism"]
    text = Realism.from_dict(r).describe() if "rows" not in r else "one per trajectory"
    return (f"Realism {text}. The controllers saw measured positions and estimated velocities "
            "(result.npz: q_meas, v_meas); every metric is on the true error q - q_d.\n\n")


@dataclass
class Comparison:
    """The runs of one comparison and what was written.

    Attributes:
        robot: robot name.
        scenario: scenario name.
        results: controller -> run.
        files: paths written.
        interrupted: Ctrl-C stopped the comparison; ``results`` holds the runs finished and
            the interrupted one (partial), and they were written like a finished comparison.
        envelope: what the header says of the envelope (None: the torque limits alone).
        tuning: law -> how its gains were chosen and which they were (``metrics.md``'s
            "Gains" list).
    """

    robot: str
    scenario: str
    results: dict[str, SimulationResult]
    files: list[Path]
    interrupted: bool = False
    envelope: str | None = None
    tuning: dict[str, str] = field(default_factory=dict)

    def table(self) -> str:
        """The metrics as a Markdown table (with a ``conditions`` column when a law ran under
        other conditions than the rest)."""
        return markdown_table(*_rows_and_columns(self.results))

    def conditions(self) -> str:
        """The conditions every law ran under, stated once (:func:`conditions_header`)."""
        return conditions_header(self.results, scenario=self.scenario, envelope=self.envelope)

    def _repr_markdown_(self) -> str:
        return f"**{self.robot} / {self.scenario}**\n\n{self.table()}"

    def plot(self, quantity: str = "error", **kw: Any) -> Figure:
        """The overlaid runs (:func:`~fixedtime_robot.viz.plotting.comparison_figure`).

        Args:
            quantity: ``"error"`` or ``"torque"``.
            **kw: ``title``, ``joints``.

        Returns:
            A matplotlib Figure.
        """
        from ..viz.plotting import comparison_figure

        kw.setdefault("title", f"{self.robot} - {self.scenario}")
        return comparison_figure(self.results, quantity=quantity, **kw)

    def play(self, controllers: Sequence[str] | None = None, **kw: Any) -> Playback:
        """Inline playback of the runs, one viewer per controller.

        Args:
            controllers: which runs (default all).
            **kw: ``fps``, ``meshes``, ``ghost``, ``height``
                (:func:`~fixedtime_robot.viz.notebook.playback`).

        Returns:
            The :class:`~fixedtime_robot.viz.notebook.Playback`.

        Raises:
            InvalidArgumentError: a controller that is not in the comparison.
        """
        from ..viz.notebook import playback

        names = list(self.results) if controllers is None else list(controllers)
        missing = [c for c in names if c not in self.results]
        if missing:
            raise InvalidArgumentError(
                f"no run of {missing} in this comparison; it has {list(self.results)}")
        return playback({c: self.results[c] for c in names}, **kw)


def _rows_and_columns(results: Mapping[str, SimulationResult]
                      ) -> tuple[list[dict[str, str]], tuple[str, ...]]:
    """The metrics rows and their columns: :data:`COLUMNS`, plus ``conditions`` where a law's
    conditions differ from the header's."""
    rows = metrics_rows(results)
    differ = condition_differences(results)
    if not differ:
        return rows, COLUMNS
    for row in rows:
        row["conditions"] = differ.get(row["controller"], "as stated")
    return rows, (*COLUMNS, "conditions")


def with_siblings(controllers: Sequence[str], cf: Any) -> list[str]:
    """A default set of laws for a controller file of the default law (``fixed-tsmc-metric``):
    the TSMC and FTSMC on its chassis (:data:`SIBLING_OF`) in place of the paper's
    constant-:math:`M_0` ones, so that the laws differ by their surface only; unchanged
    otherwise (the paper's runs keep the paper's baselines)."""
    if cf is None or cf.law != "fixed-tsmc-metric":
        return list(controllers)
    return list(dict.fromkeys(SIBLING_OF.get(c, c) for c in controllers))


def siblings_for_the_target(law_spec: dict[str, RunSpec], cf: Any) -> dict[str, str]:
    """With a controller file designed for a target T, design each sibling in ``law_spec``
    (``design --law tsmc-metric|ftsmc-metric``, :mod:`~fixedtime_robot.design.siblings`) for
    the same T, covered error, envelope, torque limits, chattering budget and draws, under the
    spec's realism and payload, and run it from that design's controller file (in
    ``law_spec``, in place).

    Returns:
        law -> ``"designed for T = ...: the gains"`` or why it keeps its default gains.
    """
    from ..design.common import SIBLING_LAWS, InfeasibleTargetError
    from ..design.target import design
    from ..sim.envelope import Envelope

    out: dict[str, str] = {}
    made = (cf.design or {}) if cf is not None else {}
    target = made.get("target_T")
    if target is None:
        return out
    E = float(made.get("max_initial_error", 1.0))
    env = made.get("envelope")
    for c, s in law_spec.items():
        if c not in SIBLING_LAWS or c == cf.law:
            continue
        try:
            # the arm as the file built it (locks, rotor inertia, repairs), without its law
            arm = s.replace(controller_file=None, law=c,
                            robot=s.replace(controller_file=cf).load_robot())
            d = design(arm, float(target), max_initial_error=E,
                       envelope=Envelope.from_dict(env) if env else None,
                       torque_limits=bool(made.get("torque_limits", True)),
                       verify_samples=int(made.get("verified_draws", 200)),
                       chattering=made.get("chattering_budget"))
        except InfeasibleTargetError as exc:
            out[c] = f"default gains: design refused T = {target:g} s ({exc})"
            continue
        law_spec[c] = s.replace(controller_file=d.controller_file, gains=None)
        g = d.controller_file.gains
        shown = ", ".join(f"{k}={g[k]:.4g}" if isinstance(g[k], float) else f"{k}={g[k]}"
                          for k in ("m", "n", "Gamma1", "Gamma2", "lam", "edot_max", "k",
                                    "kappa0", "r", "phi") if k in g)
        out[c] = (f"designed for T = {target:g} s over {E:g} rad on the default law's chassis "
                  f"(T_verified {d.T_verified:.3g} s; no Theorem 1): {shown}")
    return out


def gains_text(gains: Mapping[str, Any]) -> str:
    """A law's gains in one line (the bounds and the period left out)."""
    g = dict(gains or {})
    skip = {"beta_M", "beta_C", "beta_g", "beta_d", "mu1", "mu2", "M_d", "nu", "m1", "m2", "b0",
            "b1", "b2", "c", "D", "dt", "lam_inv", "m_ref"}

    def fmt(v: Any) -> str:
        if isinstance(v, list) and v and len(set(map(str, v))) == 1:
            v = v[0]
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    return ", ".join(f"{k}={fmt(v)}" for k, v in g.items() if k not in skip)


def _envelope_note(spec: RunSpec) -> str | None:
    """The controller file's envelope, which ``compare`` (the simulator, with the torque limits
    alone) does not apply to any law; None without one."""
    cf = spec.controller_file
    env = (getattr(cf, "design", None) or {}).get("envelope") if cf is not None else None
    if not env:
        return None
    return (f"none applied to any law (the controller file was verified inside the "
            f"{env.get('name', 'given')} envelope; `run --backend sim` applies it)")


def compare(robot: RunSpec | Any, controllers: Sequence[str] | None = None,
            scenario: str | None = None, *, out: str | os.PathLike[str] | None = None,
            error_bound: float = np.inf, **fields: Any) -> Comparison:
    """Run several controllers on one scenario with shared plant, nominal model and bounds.

    Args:
        robot: a :class:`~fixedtime_robot.sim.spec.RunSpec` (its ``law`` is ignored: each of
            ``controllers`` runs), or the arm (name or URDF path).
        controllers: registry names; default
            :func:`~fixedtime_robot.sim.scenarios.default_controllers` (both Fixed TSMC laws and
            the baselines; on arms other than the paper's, computed torque with integral
            action too), a controller file's law first; with a file of the default law
            (``fixed-tsmc-metric``) its TSMC and FTSMC siblings, each designed for the file's
            T (:func:`siblings_for_the_target`), in place of the paper's constant-M0 ones
            (:func:`with_siblings`). ``metrics.md`` lists the gains each law ran with.
        scenario: scenario name (default per robot).
        out: directory for results, tables and figures (None writes nothing).
        error_bound: stop a run, as diverged, once its ||e|| exceeds this [rad].
        **fields: :class:`~fixedtime_robot.sim.spec.RunSpec` fields (``dt``, ``duration``,
            ``mass_scale``, ``bounds``, ...). ``gains`` apply to every law. Every law runs
            under one realism (the one given, else a controller file's profile:
            :func:`one_set_of_conditions`), payload, reference and initial state; the
            ``metrics.md`` header states them once.

    Returns:
        The :class:`Comparison`.

    Raises:
        InvalidArgumentError: no controller given.
    """
    if scenario is not None:
        fields["scenario"] = scenario
    spec = one_set_of_conditions(RunSpec.of(robot, "compare", **fields))
    controllers = law_list(controllers)
    cf = spec.controller_file
    if controllers is None:  # a controller file's law first, as in a campaign
        controllers = with_siblings(([] if cf is None else [cf.law]) + [
            c for c in default_controllers(spec.robot_name) if cf is None or c != cf.law], cf)
    if not controllers:
        raise InvalidArgumentError("give at least one controller, e.g. fixed-tsmc,tsmc")
    results: dict[str, SimulationResult] = {}
    plant = None
    spec = spec.replace(bound_laws=tuple(controllers))
    law_spec: dict[str, RunSpec] = {}
    tuning: dict[str, str] = {}
    for name in controllers:
        run = build_run(law_spec.get(name, spec), law=name)
        if plant is None:  # loaded once, and the bounds estimated once, for every law
            plant = run.robot
            spec = spec.replace(robot=plant, bounds=run.bounds)
            law_spec = {c: spec for c in controllers}
            tuning = siblings_for_the_target(law_spec, cf)  # the siblings for the file's T
        results[name] = run.simulate(error_bound=error_bound)
        ran = gains_text(results[name].meta.get("gains") or {})
        if cf is not None and name == cf.law:
            tuning[name] = f"the controller file's: {ran}"
        elif name not in tuning:
            tuning[name] = f"the scenario's defaults: {ran}"
        if results[name].status == "interrupted":  # Ctrl-C: keep what ran, skip the others
            break
    sc = next(iter(results.values())).meta["scenario"]
    files: list[Path] = []
    if out is not None:
        d = Path(out)
        d.mkdir(parents=True, exist_ok=True)
        for name, res in results.items():
            res.save(d / name)
        rows, columns = _rows_and_columns(results)
        title = f"{plant.name if plant else spec.robot_name} - {sc}"
        header = conditions_header(results, scenario=sc, envelope=_envelope_note(spec))
        gains = "".join(f"- {c}: {tuning[c]}\n" for c in results if c in tuning)
        atomic_write_text(d / "metrics.md", f"# {title}\n\n{header}{realism_note(results)}"
                          f"{markdown_table(rows, columns)}\n\nGains:\n\n{gains}")
        files += [d / "metrics.md", write_csv(rows, d / "metrics.csv", columns),
                  plot_comparison(results, d / "errors.png", quantity="error", title=title),
                  plot_comparison(results, d / "torques.png", quantity="torque", title=title)]
    return Comparison(plant.name if plant else spec.robot_name, sc, results, files,
                      interrupted=results[name].status == "interrupted",
                      envelope=_envelope_note(spec), tuning=tuning)
