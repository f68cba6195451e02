"""What a certificate says, as structured statements: the guarantees and the scope (docs/architecture.md, "verify").

A guarantee is a :class:`Statement`: its ``kind``, its ``title``, its sentence as a sequence of words and
:class:`Formula` pieces, an optional displayed equation and the numbers it prints. The JSON keeps the plain
sentence (``guarantees``, as before) beside the structure (``statements``); a report typesets the formulas from
the structure and never parses the sentence. The words are in one place, here; the stages only give numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexcert.sim import CONTROLLERS

__all__ = ["Formula", "Statement", "Scope", "FORMULAS", "guarantees", "continuous_guarantees",
           "implemented_only_guarantees", "evidence_guarantees", "rest_gain_statement", "implemented_claim",
           "implemented_proven", "law_text", "set_point_text", "continuous_scope", "implemented_only_scope"]


@dataclass(frozen=True)
class Formula:
    """A formula of a sentence: ``plain`` (Unicode, as the sentence reads) and ``typst`` (Typst maths)."""

    plain: str
    typst: str

    def to_dict(self) -> dict:
        return {"plain": self.plain, "typst": self.typst}


@dataclass(frozen=True)
class Statement:
    """One printed guarantee.

    Attributes
    ----------
    kind : str
        What it states, for code: ``ugas``, ``lyapunov-decrease``, ``region-of-attraction``, ``passivity``,
        ``error-bound``, ``torque-error-gain``, ``torque-error-gain-from-rest``, ``implemented-loop``,
        ``task-inertia-bounds`` or ``evidence-only``.
    title : str
        Its heading as printed (``Passivity``).
    parts : tuple of (str or Formula)
        The sentence after the heading, in reading order.
    display : Formula or None
        An equation printed after the sentence, where the sentence names a quantity without its formula.
    values : dict
        The numbers the sentence prints, by name (``gamma``, ``c_star``, ...), as they were before rounding.
    """

    kind: str
    title: str
    parts: tuple
    display: Formula | None = None
    values: dict = field(default_factory=dict)

    @property
    def sentence(self) -> str:
        """The sentence after the heading, with each formula in its plain form."""
        return "".join(p.plain if isinstance(p, Formula) else p for p in self.parts)

    @property
    def text(self) -> str:
        """``title: sentence``, the guarantee as the JSON's ``guarantees`` prints it."""
        return f"{self.title}: {self.sentence}"

    def to_dict(self) -> dict:
        return {"kind": self.kind, "title": self.title, "text": self.text,
                "parts": [p.to_dict() if isinstance(p, Formula) else {"text": p} for p in self.parts],
                "display": None if self.display is None else self.display.to_dict(), "values": dict(self.values)}


@dataclass(frozen=True)
class Scope:
    """What a verdict is about: the controller, the time model, the plant model and the configurations."""

    controller: str
    time: str
    model: str
    configurations: str

    def to_dict(self) -> dict:
        return {"controller": self.controller, "time": self.time, "model": self.model,
                "configurations": self.configurations}


_PASSIVITY = Formula("V_c(t) − V_c(0) ≤ ∫ ė_xᵀF_ext dt", '$V_c (t) - V_c (0) <= integral_0^t dot(e)_x^T F_"ext" dif s$')
_ERROR_BOUND = Formula("‖e_x(t)‖ ≤ sqrt(2 V_c(0) / λ_min(K_d))", '$norm(e_x (t)) <= sqrt(2 V_c (0) \\/ lambda_"min" (K_d))$')
_GAIN = Formula("‖e_x(t)‖ ≤ γ ‖z₀‖", "$norm(e_x (t)) <= gamma norm(z_0)$")
_GAIN_FROM_REST = Formula("‖e_x(t)‖ ≤ γ_rest ‖z₀‖", '$norm(e_x (t)) <= gamma_"rest" norm(z_0)$')
_DECREASE = Formula("V̇_c = −ξᵀN(q)ξ < 0 (ξ ≠ 0)", "$dot(V)_c = -xi^T N(q) xi < 0 quad (xi != 0)$")
_DECREASE_ON_R = Formula("V̇_c = −ξᵀN(q)ξ < 0 (ξ ≠ 0, q ∈ R)", "$dot(V)_c = -xi^T N(q) xi < 0 quad (xi != 0, q in R)$")
_GAMMA = Formula("γ = sqrt(λ_max(P_zz) / λ_min(K_d))", '$gamma = sqrt(lambda_"max" (P_(z z)) \\/ lambda_"min" (K_d))$')
_INERTIA = Formula("λ₁ I ⪯ Λ(q) ⪯ λ₂ I", "$lambda_1 I prec.eq Lambda(q) prec.eq lambda_2 I$")

#: every formula a statement may print, plain → typeset: a report typesets a formula only through this table (a
#: formula it does not know is printed as its plain text), and the checker refuses a statement whose typeset form
#: is not the table's
FORMULAS = {f.plain: f.typst for f in (_PASSIVITY, _ERROR_BOUND, _GAIN, _GAIN_FROM_REST, _DECREASE, _DECREASE_ON_R,
                                       _GAMMA, _INERTIA)}


def law_text(name: str) -> str:
    """A registered torque law as the certificate names it: ``decoupling (11)``."""
    return f"{name} {CONTROLLERS[name].equation}".strip()


def implemented_proven(implemented: dict) -> bool:
    """Whether the implemented loop's claim is proven for every set point and plant (not evidence only)."""
    return implemented.get("coverage") in ("box", "global")


def implemented_claim(imp: dict) -> str:
    """What the implemented-loop proof established, in words (or that it is evidence only)."""
    if not implemented_proven(imp):
        return (f"its linearization was evaluated at {imp['configurations']} evidence points only (smallest margin "
                f"{imp['margin_min']:.4g}, {imp['margin_unit']}): evidence, not a proof ({imp['reason']})")
    bound = (f"every eigenvalue has real part ≤ −{imp['margin']:.4g} 1/s" if imp["time"] == "continuous" else
             f"spectral radius ≤ 1 − {imp['margin']:.4g}")
    return (f"its linearization at {imp['set_points']} is exponentially stable for every true plant with "
            f"{imp['plant_text']}: {bound}, proven in ball arithmetic over {imp['cells']} cells (a local statement "
            f"about the linearization at each set point: it holds for initial states close enough to that equilibrium, "
            f"no region of attraction is claimed; not UGAS)")


def set_point_text(n: int, q_lo, q_hi, coverage: str) -> str:
    """The set points of the implemented-loop claim, in words."""
    if coverage == "global":
        return "every set point (the box spans a whole period of every joint)"
    return (f"every set point q of the joint-space box q_min ≤ q ≤ q_max ({n} joints)"
            if np.any(np.asarray(q_hi) > np.asarray(q_lo)) else f"the set point q = {np.asarray(q_lo).tolist()}")


def _implemented_statement(imp: dict, tail: str) -> Statement:
    return Statement("implemented-loop", "Implemented loop (local, linearized)",
                     (f"the {law_text(imp['controller'])} loop as implemented ({imp['time']}): "
                      f"{implemented_claim(imp)}. {tail}",), values={"margin": imp.get("margin")})


def rest_gain_statement(value: float, where: str, proven: bool) -> Statement:
    """γ for a start at rest on the target, and at which configurations it is the maximum (DESIGN §6)."""
    tail = "." if proven else " (the maximum over those configurations; between them it is evidence, not a proof)."
    return Statement("torque-error-gain-from-rest", "Torque-error gain from rest",
                     ("starting at rest (q̇ = θ̇ = 0) on the target with torque error z₀, ", _GAIN_FROM_REST,
                      f" with γ_rest = {value:.6g} (m or rad per N m), {where}{tail}"), values={"gamma_rest": value})


def _attraction_statement(att: dict) -> Statement:
    """The region of attraction (``AttractionResult.to_dict()``) in words."""
    q = np.round(att["target_q"], 6).tolist()
    if att["c_star"] is None:
        return Statement("region-of-attraction", "Region of attraction",
                         (f"none claimed for the set point at q_d = {q}: {att['reason']}.",))
    limit = ("the target q_d (f is one-to-one on R)" if att["one_to_one"] else
             "an equilibrium with f(q) = x_d, ė = 0, z = ż = 0 in R (f is not proven one-to-one on R, so it may be "
             "another configuration with the same task coordinates)")
    torque = ("" if att["max_torque_error"] is None else
              f" — for example a start at rest on the target with torque error ‖z₀‖ < {att['max_torque_error']:.6g} "
              f"N m")
    return Statement("region-of-attraction", "Region of attraction", (
        f"for the set point x_d = f(q_d), q_d = {q}, every initial state with q(0) in R and "
        f"V_c(0) < c* = {att['c_star']:.6g} J stays in R and converges to {limit}{torque}, or a start with ė = 0, "
        f"w = 0 and ‖e_x(0)‖ < {att['max_position_error']:.6g} (m or rad). c* is a rigorous lower bound of the "
        f"minimum of ½eᵀK_de over the boundary of R (≤ {att['c_upper']:.6g}).",),
        values={"c_star": att["c_star"], "c_upper": att["c_upper"]})


def guarantees(verdict: str, cascade: bool, *, coverage: str, samples: int, gamma=None, lambda_1=None,
               lambda_2=None, rest: dict | None = None, implemented: dict | None = None,
               attraction: dict | None = None) -> tuple[Statement, ...]:
    """What a certificate guarantees, from its verdict and its numbers: the one place that decides which statements
    a certificate has. :func:`flexcert.verify.certify` calls it with what it found; the checker calls it with the
    certificate's JSON fields and requires the same statements.

    ``cascade``: the controller is the decoupling law (11) (:func:`flexcert.sim.has_cascade_certificate`);
    ``rest``: γ at rest (``value``, ``where``, ``proven_everywhere``); ``implemented``: the implemented loop's record;
    ``attraction``: ``AttractionResult.to_dict()``.
    """
    if verdict == "certified" and not cascade:
        return implemented_only_guarantees(implemented)
    if verdict == "certified":
        rest_statement = None if rest is None else rest_gain_statement(rest["value"], rest["where"],
                                                                       rest["proven_everywhere"])
        return continuous_guarantees(gamma, lambda_1, lambda_2, coverage, rest_statement, implemented, attraction)
    if verdict == "samples-only" and not cascade:
        return evidence_guarantees(f"the implemented loop passed at {implemented['configurations']} points",
                                   "set points and plants")
    if verdict == "samples-only":
        return evidence_guarantees(f"every condition passed at the {samples} sampled configurations"
                                   + ("" if implemented is None or implemented_proven(implemented) else
                                      " (and the implemented loop at its evidence points only)"))
    return ()


def continuous_guarantees(gamma, lam1, lam2, coverage: str, rest: Statement | None, implemented: dict | None,
                          attraction: dict | None = None) -> tuple[Statement, ...]:
    """The guarantees of a certified continuous certificate (Prop. 1, Prop. 2 and the bounds of DESIGN §6)."""
    everywhere = coverage == "global"
    if everywhere:
        stability = Statement("ugas", "UGAS", (
            "the closed loop (22)-(23) with F_ext = 0 is uniformly globally asymptotically stable, for every "
            "configuration (Prop. 1, Lyapunov function V_c of (28) with the certified P).",), display=_DECREASE)
    else:
        stability = Statement("lyapunov-decrease", "Lyapunov decrease", (
            "with F_ext = 0, V_c of (28) with the certified P decreases at every state with q in the box R "
            "(N(q) ≻ 0 at every point of R) away from the equilibrium (Prop. 1); which initial states provably stay "
            "in R is the region of attraction below.",), display=_DECREASE_ON_R)
    out = [stability] + ([_attraction_statement(attraction)] if attraction is not None else [])
    out.append(Statement("passivity", "Passivity", ("for ẋ_d = 0 the map F_ext → ė_x is passive with storage V_c "
                                                     "(Prop. 2): ", _PASSIVITY,
                                                     "." if everywhere else ", while q stays in R.")))
    out.append(Statement("error-bound", "Error bound", (_ERROR_BOUND, " for all t ≥ 0" + (
        "." if everywhere else " while q stays in R (in particular inside the region of attraction)."))))
    if gamma is None:
        out.append(Statement("torque-error-gain", "Torque-error gain", ("not available.",)))
    else:
        out.append(Statement("torque-error-gain", "Torque-error gain", (
            "starting on the target with ė_x(0) = 0 and w(0) = (z₀, 0), i.e. torque error z₀ and ż(0) = 0, ", _GAIN,
            f" with γ = {gamma:.6g} (m or rad per N m). This is not a start at rest: at rest ż(0) = JᵀD_dJM⁻¹z₀ ≠ 0."),
            display=_GAMMA, values={"gamma": gamma}))
    out += [rest] if rest is not None else []
    if implemented:
        out.append(_implemented_statement(implemented, "The guarantees above are for the continuous loop with the "
                                                       "perfect model."))
    out.append(Statement("task-inertia-bounds", "Task inertia bounds used by V_c", (
        f"λ₁ = {lam1:.6g}, λ₂ = {lam2:.6g} (measured at the samples; over a compact region with J nonsingular Λ is "
        f"bounded above and below by continuity).",), display=_INERTIA, values={"lambda_1": lam1, "lambda_2": lam2}))
    return tuple(out)


def implemented_only_guarantees(implemented: dict) -> tuple[Statement, ...]:
    """The guarantee of a certified law without a UGAS certificate (10): its implemented loop only."""
    return (_implemented_statement(implemented, "No UGAS, passivity or error bound is claimed for this controller."),)


def evidence_guarantees(what: str, between: str = "configurations") -> tuple[Statement, ...]:
    """A samples-only verdict's one statement: evidence at ``what``, no proof for the ``between`` in between."""
    return (Statement("evidence-only", "Evidence only", (f"{what}; this is not a proof for the {between} between "
                                                         f"them, and no stability guarantee is given.",)),)


def continuous_scope(coverage: str, rate_hz, samples: int, n: int, implemented: dict | None = None) -> Scope:
    """What a continuous certificate's verdict is about."""
    configurations = {
        "global": "every configuration (joint-space task: J ≡ I, constant D_d)",
        "box": f"every configuration of the joint-space box q_min ≤ q ≤ q_max ({n} joints)",
        "samples": f"the {samples} sampled configurations of the box only: evidence, not a proof between samples",
        "none": "none: a condition before the LMI failed, so no configuration was certified",
    }[coverage]
    time_model = "continuous time"
    if rate_hz is not None:
        time_model += f"; the torque loop alone is also checked as sampled data at {rate_hz:g} Hz (zero-order hold)"
    model = "perfect model: the plant is the model the controller uses (no model error, no delay)"
    if implemented is not None:
        time_model = (f"UGAS, passivity and the bounds: continuous time, perfect model; the loop as implemented "
                      f"({implemented['time']}) only locally (not UGAS): {implemented_claim(implemented)}")
        model = f"the guarantees: perfect model; the implemented loop: true plant with {implemented['plant_text']}"
    return Scope("decoupling torque controller (11) with the impedance law (21) after the compensation (6)",
                 time_model, model, configurations)


def implemented_only_scope(controller: str, implemented: dict) -> Scope:
    """What the verdict of a law without a UGAS certificate is about: its implemented loop."""
    equation = CONTROLLERS[controller].equation
    return Scope(f"{controller} torque controller {equation}".rstrip()
                 + " with the impedance law (21) after the compensation (6)",
                 f"the loop as implemented ({implemented['time']}), locally: {implemented_claim(implemented)}",
                 f"true plant with {implemented['plant_text']} (the controller uses the model)",
                 implemented["set_points"] if implemented_proven(implemented) else
                 f"{implemented['configurations']} evidence points only: not a proof between them")
