"""Gain sets from a spec: the public tuning API and the config-file entry point."""

from __future__ import annotations

import math

import numpy as np

from flexcert.sim import GainSet, InputError, RobotModel

from .impedance import damping_for_stiffness, impedance_from_bandwidth, inertia_at
from .linearization import linearized_closed_loop
from .torque import torque_loop_gains

__all__ = ["tune", "achieved_modes", "gains_from_config", "spec_from_config"]


def tune(robot: RobotModel, *, torque_bandwidth_hz, torque_damping_ratio, impedance_bandwidth_hz=None,
         impedance_damping_ratio=None, impedance_stiffness=None, nominal_q=None, rate_hz: float | None = None,
         configuration_dependent_damping: bool = False) -> GainSet:
    """A :class:`GainSet` from bandwidth/damping specs (DESIGN §3).

    Parameters
    ----------
    robot : RobotModel
    torque_bandwidth_hz, torque_damping_ratio : float or sequence
        ω_z/2π and ξ_z of (13), per joint.
    impedance_bandwidth_hz : float or sequence, optional
        ω_q/2π per mode (joint or task); K_d = Φᵀdiag(ω²)Φ with H = ΦᵀΦ at ``nominal_q``.
    impedance_stiffness : array_like, optional
        K_d in physical units instead of a bandwidth (a list is a diagonal).
    impedance_damping_ratio : float or sequence
        ξ per mode; D_d by double diagonalization of (K_d, H(q_nom)).
    nominal_q : array_like, optional
        Nominal pose (default zeros; required when the inertia depends on q).
    configuration_dependent_damping : bool
        Make D_d(q) the double-diagonalization damping at every q (K_d fixed).
    """
    from flexcert.sim import as_matrix

    n, m = robot.n, robot.task_dim
    q_nom = np.zeros(n) if nominal_q is None else np.asarray(nominal_q, dtype=float).reshape(-1)
    if q_nom.shape != (n,) or not np.all(np.isfinite(q_nom)):
        raise InputError("impedance.nominal_q", f"expected {n} finite numbers")
    if impedance_damping_ratio is None:
        raise InputError("impedance.damping_ratio", "missing (expected a damping ratio per mode)")
    H = inertia_at(robot, q_nom)
    if impedance_stiffness is not None:
        Kd = as_matrix(impedance_stiffness, m, "impedance.stiffness")
        Dd = damping_for_stiffness(Kd, H, impedance_damping_ratio)
    elif impedance_bandwidth_hz is not None:
        Kd, Dd = impedance_from_bandwidth(H, impedance_bandwidth_hz, impedance_damping_ratio)
    else:
        raise InputError("impedance.bandwidth_hz", "missing (expected bandwidth_hz or stiffness with damping_ratio)")
    Ks, Kt = torque_loop_gains(robot, torque_bandwidth_hz, torque_damping_ratio, rate_hz)
    damping_of_q = None
    if configuration_dependent_damping:
        xi = impedance_damping_ratio

        def damping_of_q(q, _K=Kd, _xi=xi):
            return damping_for_stiffness(_K, inertia_at(robot, q), _xi)

    spec = {"torque": {"bandwidth_hz": np.atleast_1d(torque_bandwidth_hz).tolist(),
                       "damping_ratio": np.atleast_1d(torque_damping_ratio).tolist()},
            "impedance": {"bandwidth_hz": None if impedance_bandwidth_hz is None else np.atleast_1d(impedance_bandwidth_hz).tolist(),
                          "stiffness": None if impedance_stiffness is None else np.asarray(impedance_stiffness).tolist(),
                          "damping_ratio": np.atleast_1d(impedance_damping_ratio).tolist(),
                          "nominal_q": q_nom.tolist(),
                          "configuration_dependent_damping": bool(configuration_dependent_damping)},
            "rate_hz": rate_hz}
    return GainSet(Kd, Dd, Ks, Kt, damping_of_q=damping_of_q, spec=spec)


def achieved_modes(robot: RobotModel, gains: GainSet, q_nom) -> list[dict]:
    """ω (Hz) and ξ of every pole pair of the linearized decoupled loop at ``q_nom``."""
    A = linearized_closed_loop(robot, gains, "decoupling", q_nom)
    poles = np.linalg.eigvals(A)
    modes = []
    for p in sorted((p for p in poles if p.imag >= 0), key=lambda p: abs(p)):
        w = abs(p)
        modes.append({"pole": [float(p.real), float(p.imag)], "omega_hz": float(w / (2 * math.pi)),
                      "damping_ratio": float(-p.real / w) if w > 0 else 1.0})
    return modes


def spec_from_config(data: dict, robot: RobotModel) -> dict:
    """Keyword arguments of :func:`tune` from a config's ``[impedance]`` and ``[torque]`` specs."""
    imp, tor = data.get("impedance", {}) or {}, data.get("torque", {}) or {}
    for sec, name in ((imp, "impedance"), (tor, "torque")):
        if not isinstance(sec, dict):
            raise InputError(name, f"expected a table [{name}]")
    if "bandwidth_hz" not in tor:
        raise InputError("torque.bandwidth_hz", "missing (a spec needs the torque-loop bandwidth and damping_ratio)")
    def nums(sec, key, field, required=True):
        if key not in sec:
            if required:
                raise InputError(field, "missing")
            return None
        val = sec[key]
        if isinstance(val, bool) or not (isinstance(val, (int, float)) or (isinstance(val, list) and all(
                isinstance(v, (int, float, list)) and not isinstance(v, bool) for v in val))):
            raise InputError(field, "expected a number or a list of numbers")
        return val
    out = {"torque_bandwidth_hz": nums(tor, "bandwidth_hz", "torque.bandwidth_hz"),
           "torque_damping_ratio": nums(tor, "damping_ratio", "torque.damping_ratio"),
           "impedance_damping_ratio": nums(imp, "damping_ratio", "impedance.damping_ratio")}
    if "bandwidth_hz" in imp:
        out["impedance_bandwidth_hz"] = nums(imp, "bandwidth_hz", "impedance.bandwidth_hz")
    elif "stiffness" in imp:
        out["impedance_stiffness"] = nums(imp, "stiffness", "impedance.stiffness")
    else:
        raise InputError("impedance.bandwidth_hz", "missing (expected bandwidth_hz, or stiffness with damping_ratio)")
    if "nominal_q" in imp:
        out["nominal_q"] = nums(imp, "nominal_q", "impedance.nominal_q")
    elif robot.n > 1:
        raise InputError("impedance.nominal_q", f"missing (expected {robot.n} joint angles of the nominal pose)")
    if "rate_hz" in tor:
        out["rate_hz"] = float(nums(tor, "rate_hz", "torque.rate_hz"))
    cdd = imp.get("configuration_dependent_damping", False)
    if not isinstance(cdd, bool):
        raise InputError("impedance.configuration_dependent_damping", "expected true or false")
    out["configuration_dependent_damping"] = cdd
    for key in ("torque_bandwidth_hz", "torque_damping_ratio", "impedance_damping_ratio", "impedance_bandwidth_hz"):
        if key in out:
            arr = np.atleast_1d(np.asarray(out[key], dtype=float))
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                field = key.replace("torque_", "torque.").replace("impedance_", "impedance.")
                raise InputError(field, "expected positive finite numbers")
    return out


def gains_from_config(data: dict, robot: RobotModel) -> GainSet:
    """The :class:`GainSet` of a config whose ``[impedance]``/``[torque]`` hold specs."""
    return tune(robot, **spec_from_config(data, robot))
