r"""Re-check a saved certificate without trusting the prover (DESIGN §15; README "flexcert check").

This module is the checker a reviewer audits. It takes the certificate JSON, the robot and gains
built from the config it names, and the input files' fresh hashes, and re-derives every number a
verdict rests on. It imports numpy, python-flint, the robot model (:mod:`flexcert.sim`) and, for
``full``, the generic ball evaluator of CasADi expressions (:class:`flexcert.verify.balls.BallProgram`);
none of the prover's bound code (``verify/coverage.py``, ``sim/chain.py``, ``verify/lmi.py``,
``verify/exact.py``, ``verify/certificate.py``), which a test enforces. It uses the words flexcert prints
(``verify/statements.py``, no bound in them) to make the guarantees again from the certificate's fields.

What it checks, each a named :class:`CheckItem`:

``inputs``
    the SHA-256 of the config and of the URDF's content against the files;
``gains``
    the certificate's K_d, D_d, K_s, K_t against the gains the config gives;
``P_positive_definite``, ``Q_positive_definite``
    with ``A = [[0, I], [−(K_t + KB⁻¹), −K_s]]`` built in exact rationals from the config's K, B and
    the gains (not the JSON's A), P taken at its exact binary value: P ≻ 0 and
    ``Q = −(AᵀP + PA) ≻ 0`` by Sylvester's criterion (exact leading principal minors, a method of its
    own, not the prover's LDLᵀ);
``lmi_blocks``
    at the critical and worst samples the certificate names (inside its box):
    ``[[2J(q)ᵀD_dJ(q), E₁ᵀ], [E₁, Q]] ≻ 0`` exactly, J from the model at q;
``gamma``
    the printed γ equals ``sqrt(λ_max(P_zz)/λ_min(K_d))`` (relative 1e-9);
``claims``
    what the config asks for: the controller (an SP certificate has no P; a decoupling one must), the
    implemented loop when ``[controller]``/``[plant]`` make it part of the verdict, the region's box;
``verdict``
    "certified" only with every condition of the verdict passed, a box or global coverage and, when the
    implemented loop is part of it, its proof;
``printed``
    what a report prints beside P is what was checked: A and Q (from the config and P), the robot, the γ in
    the guarantees;
``cell_centres``
    a box coverage's cell tree tiles the box with as many cells as claimed, and N ≻ 0 and σ_min(J) ≥ σ̲ hold at
    every cell centre (floats: this refutes, ``coverage`` proves); a global coverage is a joint-space task
    with constant D_d;
``implemented_evidence``
    the implemented loop's float margin at the box's corners × the parameter set's vertices is positive (a
    refutation test; the proof's cells are not re-checked);
``coverage`` (``full``)
    every cell of the box coverage rebuilt from the box and the bisection tree, with exact dyadic
    ends, and ``2J(q)ᵀD_dJ(q) − (Q⁻¹)_zz ≻ 0`` and ``J(q)ᵀJ(q) ⪰ σ̲²I`` proven on each by ball
    arithmetic in the mean-value form (J and ∂J from the model's CasADi expressions, enclosed over the
    cell); a cell the bound cannot prove is bisected further (a finer tiling proves the same claim);
    a global coverage (joint space, constant D_d) needs nothing beyond the blocks.

Not re-checked: the implemented-loop proof's cells (their Lyapunov matrices are not in the JSON) and
the region of attraction; the result's ``scope`` says so.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np
from flint import arb, arb_mat, fmpq, fmpq_mat

from flexcert.sim import counted, has_cascade_certificate, plain_data

from .statements import guarantees

__all__ = ["CheckItem", "CheckResult", "Claims", "check_certificate", "recorded_plugins", "VERDICTS", "GAMMA_TOLERANCE", "GAINS_TOLERANCE"]

#: the verdicts a certificate can state
VERDICTS = ("certified", "not-certified", "samples-only")
#: relative tolerance between the printed γ and the checker's
GAMMA_TOLERANCE = 1e-9
#: relative tolerance (in the norm) between the certificate's gains and the config's
GAINS_TOLERANCE = 1e-12
#: extra bisections per coverage cell the checker may spend before it gives up on the cell
CELL_REFINEMENTS = 64
_TREE_DIGITS = "0123456789abcdefghijklmnopqrstuvwxyz"


@dataclass
class CheckItem:
    """One check: its name, whether it passed, and what was compared."""

    name: str
    passed: bool
    detail: str

    def to_dict(self) -> dict:
        return {"name": self.name, "passed": self.passed, "detail": self.detail}


@dataclass
class CheckResult:
    """Outcome of :func:`check_certificate`.

    Attributes
    ----------
    valid : bool
        Every check passed.
    checks : list of CheckItem
    scope : str
        What was re-checked and what was not.
    """

    valid: bool
    checks: list = field(default_factory=list)
    scope: str = ""

    @property
    def failed(self) -> list:
        return [c for c in self.checks if not c.passed]

    @property
    def message(self) -> str:
        """One line: the first failed check and why, or what was checked."""
        bad = self.failed
        if bad:
            return f"{bad[0].name}: {bad[0].detail}"
        return f"valid ({', '.join(c.name for c in self.checks)})"

    def to_dict(self) -> dict:
        return {"valid": self.valid, "checks": [c.to_dict() for c in self.checks], "scope": self.scope,
                "message": self.message}


# --- exact rational linear algebra (independent of verify/exact.py) -----------------------------------------------

def _rational(M) -> fmpq_mat:
    M = np.atleast_2d(np.asarray(M, dtype=float))
    return fmpq_mat([[fmpq(*float(x).as_integer_ratio()) for x in row] for row in M.tolist()])


def _symmetric_positive_definite(M: fmpq_mat) -> tuple[bool, str]:
    """Sylvester's criterion: symmetric and every leading principal minor > 0 (exact)."""
    n = M.nrows()
    if any(M[i, j] != M[j, i] for i in range(n) for j in range(i)):
        return False, "not symmetric"
    for k in range(1, n + 1):
        minor = fmpq_mat([[M[i, j] for j in range(k)] for i in range(k)]).det()
        if minor <= 0:
            return False, f"leading principal minor of order {k} is {float(minor):.3g} ≤ 0"
    return True, f"{n} leading principal minors > 0"


def _torque_loop_exact(K, B, Ks, Kt) -> fmpq_mat:
    """``A = [[0, I], [−(K_t + KB⁻¹), −K_s]]`` (docs/theory.md §2-4) in exact rationals."""
    n = len(K)
    Kr, Br, Ksr, Ktr = _rational(np.reshape(K, (1, -1))), _rational(np.reshape(B, (1, -1))), _rational(Ks), \
        _rational(Kt)
    rows = [[fmpq(0)] * (2 * n) for _ in range(2 * n)]
    for i in range(n):
        rows[i][n + i] = fmpq(1)
        for j in range(n):
            rows[n + i][j] = -Ktr[i, j] - (Kr[0, i] / Br[0, i] if i == j else 0)
            rows[n + i][n + j] = -Ksr[i, j]
    return fmpq_mat(rows)


def _lmi_block(S: fmpq_mat, Q: fmpq_mat) -> fmpq_mat:
    n, m = S.nrows(), Q.nrows()
    rows = [[fmpq(0)] * (n + m) for _ in range(n + m)]
    for i in range(n):
        rows[i][n + i] = rows[n + i][i] = fmpq(1)
        for j in range(n):
            rows[i][j] = S[i, j]
    for i in range(m):
        for j in range(m):
            rows[n + i][n + j] = Q[i, j]
    return fmpq_mat(rows)


# --- the checks ------------------------------------------------------------------------------------------------------

def recorded_plugins(listed) -> dict | None:
    """``inputs.plugins`` (a list of ``{path, sha256}``) as ``{path: sha256}``; ``{}`` when absent, None when it
    is not such a list."""
    if listed is None:
        return {}
    if not isinstance(listed, list) or not all(isinstance(x, dict) and isinstance(x.get("path"), str) and
                                               isinstance(x.get("sha256"), str) for x in listed):
        return None
    return {x["path"]: x["sha256"] for x in listed}


def _inputs_item(cert: dict, inputs: dict | None) -> CheckItem:
    recorded = cert.get("inputs")
    if not recorded:
        return CheckItem("inputs", False, "the certificate records no input hashes (made without a config, or by "
                                          "flexcert < 0.3): it is not bound to any robot")
    if inputs is None:
        return CheckItem("inputs", False, "no input files to compare with")
    for key in ("config", "urdf"):
        if (key in recorded) != (key in inputs):
            return CheckItem("inputs", False, f"the certificate {'names' if key in recorded else 'does not name'} "
                                              f"a {key} file, the config {'does not' if key in recorded else 'does'}")
        if key in recorded and recorded[key]["sha256"] != inputs[key]["sha256"]:
            return CheckItem("inputs", False, f"the {key} file {inputs[key]['path']} has SHA-256 "
                                              f"{inputs[key]['sha256'][:16]}…, the certificate was made for "
                                              f"{recorded[key]['sha256'][:16]}… (the file changed)")
    mine, theirs = recorded_plugins(inputs.get("plugins")), recorded_plugins(recorded.get("plugins"))
    if mine is None or theirs is None:
        return CheckItem("inputs", False, "the plugins are not a list of files with path and sha256")
    if sorted(mine) != sorted(theirs):
        return CheckItem("inputs", False, f"the certificate was made with the plugins {sorted(theirs)}, the config "
                                          f"names {sorted(mine)}")
    for path, digest in theirs.items():
        if mine[path] != digest:
            return CheckItem("inputs", False, f"the plugin {path} has SHA-256 {mine[path][:16]}…, the certificate was "
                                              f"made for {digest[:16]}… (the file changed)")
    names = " and ".join([f"{k} {inputs[k]['path']}" for k in ("config", "urdf") if k in inputs]
                         + [f"plugin {path}" for path in mine])
    return CheckItem("inputs", True, f"SHA-256 of {names} as recorded")


def _gains_item(cert: dict, gains) -> CheckItem:
    for key in ("Kd", "Dd", "Ks", "Kt"):
        mine = np.asarray(getattr(gains, key), dtype=float)
        theirs = np.asarray(cert["gains"].get(key), dtype=float)
        if theirs.shape != mine.shape or not np.all(np.isfinite(theirs)):
            return CheckItem("gains", False, f"gains.{key} has shape {theirs.shape}, the config gives {mine.shape}")
        gap = float(np.linalg.norm(theirs - mine)) / max(float(np.linalg.norm(mine)), 1e-300)
        if not gap <= GAINS_TOLERANCE:                    # NaN-safe
            return CheckItem("gains", False, f"gains.{key} differs from the config's by {gap:.3g} (relative, "
                                             f"tolerance {GAINS_TOLERANCE:g})")
    if bool(cert["gains"].get("configuration_dependent_damping")) != (gains.damping_of_q is not None):
        return CheckItem("gains", False, "gains.configuration_dependent_damping differs from the config")
    return CheckItem("gains", True, "K_d, D_d, K_s, K_t equal the config's")


def _verdict_item(cert: dict) -> CheckItem:
    verdict = cert["verdict"]
    conds = cert.get("conditions") or []
    failing = [c.get("name") for c in conds if c.get("in_verdict", True) and not c.get("passed")]
    if bool(cert.get("certified")) != (verdict == "certified"):
        return CheckItem("verdict", False, f"'certified' is {cert.get('certified')} with the verdict {verdict!r}")
    if verdict == "certified":
        if failing:
            return CheckItem("verdict", False, f"certified with failed conditions: {', '.join(map(str, failing))}")
        if cert.get("coverage") not in ("box", "global"):
            return CheckItem("verdict", False, f"certified with coverage {cert.get('coverage')!r} (box or global "
                                               "needed)")
        imp = cert.get("implemented")
        if imp is not None and imp.get("coverage") not in ("box", "global"):
            return CheckItem("verdict", False, f"certified while the implemented loop is proven at "
                                               f"{imp.get('coverage')!r} only")
    return CheckItem("verdict", True, f"{verdict} is consistent with its conditions")


@dataclass
class Claims:
    """What the config says the certificate must be about (built by ``flexcert.reports.config.certificate_claims``).

    Attributes
    ----------
    controller : {"decoupling", "singular-perturbation"}
    implemented : bool
        The loop as implemented is part of the verdict (a rate, a plant error or the SP controller).
    timing, error
        The implemented loop's :class:`~flexcert.sim.Timing` and :class:`~flexcert.sim.PlantError` (or None).
    q_min, q_max : list or None
        The config's region box (None: no ``[region]``, the claimed set is the certifier's).
    """

    controller: str = "decoupling"
    implemented: bool = False
    timing: object = None
    error: object = None
    q_min: list | None = None
    q_max: list | None = None


def _claims_item(cert: dict, claims: Claims | None) -> CheckItem:
    if claims is None:
        return CheckItem("claims", False, "no config claims to compare with (what controller, loop and box it is for)")
    imp = cert.get("implemented")
    if claims.implemented:
        if not isinstance(imp, dict) or imp.get("controller") != claims.controller:
            return CheckItem("claims", False, f"the config asks for the implemented loop of the {claims.controller} "
                                              f"controller; the certificate has "
                                              f"{'none' if not isinstance(imp, dict) else imp.get('controller')}")
    elif imp is not None:
        return CheckItem("claims", False, "the certificate has an implemented-loop part the config does not ask for")
    if has_cascade_certificate(claims.controller) and cert["verdict"] != "not-certified" \
            and (cert.get("matrices") or {}).get("P") is None:
        return CheckItem("claims", False, "a decoupling certificate without P")
    box = (cert.get("region") or {}).get("box") or {}
    if claims.q_min is not None:
        mine = (np.asarray(claims.q_min, float).tolist(), np.asarray(claims.q_max, float).tolist())
        theirs = (box.get("q_min"), box.get("q_max"))
        if [np.asarray(x, float).tolist() if x is not None else None for x in theirs] != list(mine):
            return CheckItem("claims", False, f"region.box is {theirs[0]} … {theirs[1]}, the config's region is "
                                              f"{mine[0]} … {mine[1]}")
    return CheckItem("claims", True, f"{claims.controller} controller, "
                                     f"{'with' if claims.implemented else 'without'} the implemented loop, the "
                                     f"config's box")


def _implemented_evidence_item(cert: dict, robot, gains, claims: Claims) -> CheckItem:
    """The implemented loop's float margin at the box's corners × the parameter set's vertices: a stable
    claim refuted at a corner is invalid (evidence can refute, never prove)."""
    import itertools

    from flexcert.tuning import loop_stability

    box = cert["region"]["box"]
    lo, hi = np.asarray(box["q_min"], float), np.asarray(box["q_max"], float)
    corners = [np.where(np.array(c, bool), hi, lo) for c in itertools.product((0, 1), repeat=robot.n)] \
        if robot.n <= 8 else [0.5 * (lo + hi)]
    error = claims.error
    if error is None:
        plants = [None]
    else:
        ranges = error.ranges(robot.n)
        names = [(name, k) for name, (a, b) in ranges.items() for k in range(a.size) if a[k] != b[k]][:6]
        plants = []
        for pick in itertools.product((0, 1), repeat=len(names)):
            values = {name: a.copy() for name, (a, b) in ranges.items()}
            for (name, k), side in zip(names, pick):
                values[name][k] = ranges[name][side][k]
            plants.append(error.at(values))
    worst = None
    for q in corners:
        for plant in plants:
            margin = loop_stability(robot, gains, claims.controller, q, claims.timing, plant).margin
            if worst is None or margin < worst[0]:
                worst = (margin, q)
    if worst[0] <= 0:
        return CheckItem("implemented_evidence", False, f"the implemented loop is not stable at the corner q = "
                                                        f"{np.round(worst[1], 6).tolist()} (margin {worst[0]:.3g})")
    return CheckItem("implemented_evidence", True, f"stable at the {len(corners)} corners × {len(plants)} plants "
                                                   f"(smallest margin {worst[0]:.3g}; evidence, the proof's cells are "
                                                   "not re-checked)")


def _printed_items(cert: dict, robot, gains, P: np.ndarray) -> CheckItem:
    """What a report prints beside P: A, Q, the robot, the γ of the guarantees, must be what was checked."""
    import json
    import re

    from flexcert.sim import plain_data, torque_loop_matrix

    A = np.asarray(torque_loop_matrix(robot, gains), dtype=float)
    for name, mine in (("A", A), ("Q", -(A.T @ P + P @ A))):
        theirs = _matrix(cert, name)
        if theirs is None or isinstance(theirs, str) or theirs.shape != mine.shape or \
                not np.linalg.norm(theirs - mine) <= 1e-9 * max(np.linalg.norm(mine), 1e-300):
            return CheckItem("printed", False, f"matrices.{name} is not the one the config and P give")
    mine = json.loads(json.dumps(plain_data(robot.describe())))
    if isinstance(cert.get("robot"), dict) and "coordinate_groups" not in cert["robot"]:
        mine.pop("coordinate_groups", None)        # a certificate of an earlier version: its units from `angular`
    if mine != cert.get("robot"):
        return CheckItem("printed", False, "robot (the model, K, B printed in the report) is not the config's robot")
    gamma = cert.get("gamma")
    for text in cert.get("guarantees") or []:
        for printed in re.findall(r"γ = ([-+0-9.eE]+)", str(text)):
            if gamma is None or float(printed.rstrip(".")) != float(f"{gamma:.6g}"):
                return CheckItem("printed", False, f"a guarantee prints γ = {printed}, the certificate's γ is {gamma}")
    return CheckItem("printed", True, "A, Q, the robot and the γ of the guarantees are the ones checked")


#: the certificate format from which the guarantees carry their statements
STATEMENTS_FORMAT = 4


def _statements_item(cert: dict, claims) -> CheckItem:
    """The guarantees are what flexcert says for this verdict and these numbers (format 4 on): the statements are
    made again from the certificate's own fields (:func:`flexcert.verify.statements.guarantees`) and must be the
    recorded ones, kind, words, formulas (typeset as the table gives them) and numbers, and the sentences their
    texts. A statement no verdict has (a UGAS on a box, any guarantee on a refusal) is refused with them."""
    version = str(cert.get("format", "")).rpartition("/")[2]
    if not version.isdigit() or int(version) < STATEMENTS_FORMAT:
        return CheckItem("statements", True, f"format {cert.get('format')}: the guarantees carry no statements")
    recorded = cert.get("statements")
    if not isinstance(recorded, list):
        return CheckItem("statements", False, "the certificate's statements are missing or not a list")
    law = claims.controller if claims is not None else (cert.get("implemented") or {}).get("controller", "decoupling")
    region, margins = cert.get("region") or {}, cert.get("margins") or {}
    try:
        mine = guarantees(cert["verdict"], has_cascade_certificate(law), coverage=cert.get("coverage"),
                          samples=region.get("samples"), gamma=cert.get("gamma"), lambda_1=region.get("lambda_1"),
                          lambda_2=region.get("lambda_2"), rest=margins.get("gamma_at_rest"),
                          implemented=cert.get("implemented"), attraction=cert.get("attraction"))
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        return CheckItem("statements", False, f"the certificate's fields do not make its guarantees "
                                              f"({type(exc).__name__}: {exc})")
    expected = json.loads(json.dumps(plain_data([st.to_dict() for st in mine])))
    for k in range(max(len(expected), len(recorded))):
        if k >= len(recorded) or k >= len(expected) or recorded[k] != expected[k]:
            what = (expected[k]["kind"] if k < len(expected) else f"no statement (the certificate has "
                                                                   f"{len(recorded)})")
            return CheckItem("statements", False, f"statements[{k}] is not what flexcert says for this verdict and "
                                                  f"these numbers (expected: {what})")
    if cert.get("guarantees") != [st["text"] for st in expected]:
        return CheckItem("statements", False, "the printed guarantees are not the statements' sentences")
    return CheckItem("statements", True, f"the {counted(len(expected), 'guarantee')} are what flexcert says for "
                                         f"this verdict and these numbers")


_GLOBAL_TEXT = {True: "global: a joint-space task with constant D_d",
                False: "a global coverage needs a joint-space task with constant D_d"}


def _global_premise(robot, gains) -> bool:
    """A global coverage's premise: J = I (joint space) and a constant D_d, so one block holds for every q."""
    return robot.task == "joint" and gains.damping_of_q is None


def _cell_centres_item(cert: dict, robot, gains, Q: fmpq_mat) -> CheckItem:
    """Fast refutation of a box coverage: N ≻ 0 and σ_min(J) ≥ σ̲ at every cell centre of the tree (floats;
    this can refute, not prove: ``--full`` proves each cell)."""
    kind = cert.get("coverage")
    if kind == "global":
        return CheckItem("cell_centres", _global_premise(robot, gains), _GLOBAL_TEXT[_global_premise(robot, gains)])
    if kind != "box":
        return CheckItem("cell_centres", True, f"coverage {kind!r}: no cells")
    cov = cert["region"].get("coverage") or {}
    tree, box = cov.get("cells"), cert["region"]["box"]
    if not isinstance(tree, str) or not tree:
        return CheckItem("cell_centres", False, "the certificate holds no cell tree for its box coverage")
    try:
        centres = _float_centres(tree, box["q_min"], box["q_max"])
    except ValueError as exc:
        return CheckItem("cell_centres", False, str(exc))
    if len(centres) != int(cov.get("covered_cells", -1)):
        return CheckItem("cell_centres", False, f"the tree has {len(centres)} cells, the certificate says "
                                                f"{cov.get('covered_cells')} covered")
    n = robot.n
    Qf = np.array([[float(Q[i, j]) for j in range(2 * n)] for i in range(2 * n)])
    R = np.linalg.inv(Qf)[:n, :n]
    floor = float(cert["region"]["sigma_floor"])
    D = 0.5 * (gains.Dd + gains.Dd.T)
    for q in centres:
        J = np.asarray(robot.task_jacobian(q), dtype=float)
        if np.linalg.svd(J, compute_uv=False)[-1] < floor or np.linalg.eigvalsh(2 * J.T @ D @ J - R).min() <= 0:
            return CheckItem("cell_centres", False, f"N ≻ 0 or σ_min(J) ≥ σ̲ fails at the cell centre q = "
                                                    f"{np.round(q, 6).tolist()}")
    return CheckItem("cell_centres", True, f"N ≻ 0 and σ_min(J) ≥ σ̲ at the {len(centres)} cell centres (floats)")


def _float_centres(tree: str, lo: list, hi: list) -> list:
    out = []
    for a, b in _tree_cells(tree, lo, hi, exact=False):
        out.append(0.5 * (np.asarray(a, float) + np.asarray(b, float)))
    return out


def _matrix(cert: dict, name: str):
    M = (cert.get("matrices") or {}).get(name)
    if M is None:
        return None
    M = np.asarray(M, dtype=float)
    return M if M.ndim == 2 and M.shape[0] == M.shape[1] and np.all(np.isfinite(M)) else "bad"


def _critical_configurations(cert: dict) -> list:
    exact = (cert.get("rechecks") or {}).get("exact") or {}
    return [np.asarray(b["q"], dtype=float) for b in exact.get("blocks", [])]


def _inside(q: np.ndarray, box: dict) -> bool:
    return bool(np.all(q >= np.asarray(box["q_min"], float)) and np.all(q <= np.asarray(box["q_max"], float)))


def _lyapunov_items(cert: dict, robot, gains) -> tuple[list, fmpq_mat | None]:
    """P ≻ 0, Q ≻ 0, the LMI blocks at the certificate's critical samples, γ; and the exact Q."""
    n = robot.n
    P = _matrix(cert, "P")
    if P is None:
        return [CheckItem("P_positive_definite", False, "the certificate holds no P")], None
    if isinstance(P, str) or P.shape != (2 * n, 2 * n):
        return [CheckItem("P_positive_definite", False, f"matrices.P is not a finite {2 * n}×{2 * n} matrix")], None
    if not np.array_equal(P, P.T):
        return [CheckItem("P_positive_definite", False, "matrices.P is not symmetric")], None
    items = []
    Pr = _rational(P)
    ok, why = _symmetric_positive_definite(Pr)
    items.append(CheckItem("P_positive_definite", ok, ("P ≻ 0: " if ok else "P is not positive definite: ") + why))
    A = _torque_loop_exact(robot.K, robot.B, gains.Ks, gains.Kt)
    Q = -(A.transpose() * Pr + Pr * A)
    ok, why = _symmetric_positive_definite(Q)
    items.append(CheckItem("Q_positive_definite", ok, ("Q = −(AᵀP + PA) ≻ 0 with the config's A: " if ok else
                                                       "Q = −(AᵀP + PA) is not positive definite: ") + why))
    items.append(_blocks_item(cert, robot, gains, Q))
    items.append(_gamma_item(cert, P, gains))
    return items, Q


def _blocks_item(cert: dict, robot, gains, Q: fmpq_mat) -> CheckItem:
    qs = _critical_configurations(cert)
    if not qs:
        return CheckItem("lmi_blocks", False, "the certificate names no critical samples to re-check")
    box = cert["region"]["box"]
    for q in qs:
        if q.shape != (robot.n,) or not _inside(q, box):
            return CheckItem("lmi_blocks", False, f"critical sample q = {q.tolist()} is not in the box")
        J = np.asarray(robot.task_jacobian(q), dtype=float)
        D = np.asarray(gains.damping(q), dtype=float)
        S = 2.0 * J.T @ (0.5 * (D + D.T)) @ J
        ok, why = _symmetric_positive_definite(_lmi_block(_rational(0.5 * (S + S.T)), Q))
        if not ok:
            return CheckItem("lmi_blocks", False, f"the LMI block [[2JᵀD_dJ, E₁ᵀ], [E₁, Q]] at q = "
                                                  f"{np.round(q, 6).tolist()} is not positive definite ({why})")
    return CheckItem("lmi_blocks", True, f"the LMI block is positive definite at the {len(qs)} critical/worst samples")


def _gamma_item(cert: dict, P: np.ndarray, gains) -> CheckItem:
    n = P.shape[0] // 2
    kd = float(np.linalg.eigvalsh(0.5 * (gains.Kd + gains.Kd.T)).min())
    mine = math.sqrt(max(float(np.linalg.eigvalsh(0.5 * (P[:n, :n] + P[:n, :n].T)).max()), 0.0) / kd)
    printed = cert.get("gamma")
    if printed is None or not abs(float(printed) - mine) <= GAMMA_TOLERANCE * mine:
        return CheckItem("gamma", False, f"the printed γ = {printed} is not sqrt(λ_max(P_zz)/λ_min(K_d)) = {mine:.10g}")
    return CheckItem("gamma", True, f"γ = {mine:.6g} = sqrt(λ_max(P_zz)/λ_min(K_d))")


# --- the box coverage, cell by cell ----------------------------------------------------------------------------------

def _tree_cells(tree: str, lo: list, hi: list, exact: bool = True):
    """The leaves of the bisection tree in preorder, as exact (lo, hi) lists of fmpq (floats with
    ``exact=False``, for the fast refutation only)."""
    n = len(lo)
    number = (lambda x: fmpq(*float(x).as_integer_ratio())) if exact else float
    stack, pos = [([number(x) for x in lo], [number(x) for x in hi])], 0
    while stack:
        if pos >= len(tree):
            raise ValueError("the cell tree ends early")
        a, b = stack.pop()
        ch = tree[pos]
        pos += 1
        if ch == ".":
            yield a, b
            continue
        k = _TREE_DIGITS.find(ch)
        if not 0 <= k < n:
            raise ValueError(f"the cell tree splits joint {ch!r} of {n}")
        mid = (a[k] + b[k]) / 2
        upper = (a[:k] + [mid] + a[k + 1:], b)
        lower = (a, b[:k] + [mid] + b[k + 1:])
        stack += [upper, lower]
    if pos != len(tree):
        raise ValueError(f"the cell tree has {len(tree) - pos} characters after its last leaf")


class _CellProver:
    """``2J(q)ᵀD_dJ(q) ≻ R`` and ``J(q)ᵀJ(q) ⪰ σ̲²I`` on a cell, by balls in the mean-value form."""

    def __init__(self, robot, Dd: np.ndarray, R: fmpq_mat, sigma_floor: float):
        import casadi as ca

        from flexcert.sim.autodiff import symbolic_model

        from .balls import BallProgram

        q = ca.SX.sym("q", robot.n)
        J = ca.densify(symbolic_model(robot).task_jacobian(q))
        self.n, self.m = robot.n, J.shape[0]
        self._J = BallProgram(ca.Function("J", [q], [J]))
        self._dJ = BallProgram(ca.Function("dJ", [q], [ca.densify(ca.jacobian(ca.vec(J), q))]))
        self._D = arb_mat([[arb(fmpq(*float(x).as_integer_ratio())) for x in row]
                           for row in (0.5 * (Dd + Dd.T)).tolist()])
        self._R = arb_mat([[arb(R[i, j]) for j in range(R.ncols())] for i in range(R.nrows())])
        floor = arb(fmpq(*float(sigma_floor).as_integer_ratio()))
        self._floor2 = arb_mat([[floor * floor if i == j else arb(0) for j in range(self.n)] for i in range(self.n)])

    def _matrix(self, values: list, rows: int, cols: int) -> arb_mat:
        return arb_mat([[values[c * rows + r] for c in range(cols)] for r in range(rows)])

    def prove(self, lo: list, hi: list) -> tuple[bool, int]:
        """Both conditions on the cell [lo, hi] (exact ends), and the joint to split if they fail."""
        mids = [(a + b) / 2 for a, b in zip(lo, hi)]
        centre = [arb(c) for c in mids]
        cell = [arb(a).union(arb(b)) for a, b in zip(lo, hi)]
        delta = [x - c for x, c in zip(cell, centre)]
        m, n = self.m, self.n
        Jc = self._matrix(self._J(centre), m, n)
        flat = self._dJ(cell)
        dJ = [self._matrix(flat[k * m * n:(k + 1) * m * n], m, n) for k in range(n)]
        Jcell = Jc
        for k in range(n):
            Jcell = Jcell + dJ[k] * delta[k]
        S = 2 * Jc.transpose() * self._D * Jc
        T = Jc.transpose() * Jc
        for k in range(n):
            S = S + 2 * (dJ[k].transpose() * self._D * Jcell + Jcell.transpose() * self._D * dJ[k]) * delta[k]
            T = T + (dJ[k].transpose() * Jcell + Jcell.transpose() * dJ[k]) * delta[k]
        ok = _certainly_positive(S - self._R) and _certainly_positive(T - self._floor2, strict=False)
        widths = [float(b - a) * float(np.linalg.norm(_mids(dJ[k]))) for k, (a, b) in enumerate(zip(lo, hi))]
        return ok, int(np.argmax(widths))


def _mids(M: arb_mat) -> np.ndarray:
    return np.array([[float(M[i, j].mid()) for j in range(M.ncols())] for i in range(M.nrows())])


def _certainly_positive(M: arb_mat, strict: bool = True) -> bool:
    """Every symmetric matrix in the ball matrix M is positive (semi)definite: congruence with the inverse
    of the float Cholesky factor of the midpoint, then Gershgorin's discs of the result (balls)."""
    n = M.nrows()
    if not all(M[i, j].is_finite() for i in range(n) for j in range(n)):
        return False
    mid = _mids(M)
    try:
        L = np.linalg.cholesky(0.5 * (mid + mid.T))
    except np.linalg.LinAlgError:
        return False
    X = np.linalg.inv(L)
    if not np.all(np.isfinite(X)):
        return False
    Xb = arb_mat([[arb(float(x)) for x in row] for row in X.tolist()])
    Y = Xb * M * Xb.transpose()                       # X is triangular with a nonzero diagonal: invertible
    for i in range(n):
        low = Y[i, i] - sum((arb(Y[i, j].abs_upper()) for j in range(n) if j != i), arb(0))
        if not (low > 0 if strict else low >= 0):
            return False
    return True


def _coverage_item(cert: dict, robot, gains, Q: fmpq_mat | None, progress=None) -> CheckItem:
    cov = (cert.get("region") or {}).get("coverage") or {}
    kind = cert.get("coverage")
    if kind == "global":
        ok = _global_premise(robot, gains)
        return CheckItem("coverage", ok, "global: J = I and D_d constant, so the blocks hold for every q" if ok else
                         _GLOBAL_TEXT[False])
    if kind != "box":
        return CheckItem("coverage", True, f"coverage {kind!r}: no cells to re-check")
    if Q is None:
        return CheckItem("coverage", False, "no exact Q to check the cells against")
    if gains.damping_of_q is not None:
        return CheckItem("coverage", False, "the cells of a configuration-dependent D_d(q) are not re-checked")
    tree = cov.get("cells")
    if not isinstance(tree, str) or not tree:
        return CheckItem("coverage", False, "the certificate holds no cell tree for its box coverage")
    n = robot.n
    Qinv = Q.inv()
    R = fmpq_mat([[Qinv[i, j] for j in range(n)] for i in range(n)])
    prover = _CellProver(robot, np.asarray(gains.Dd, dtype=float), R, float(cert["region"]["sigma_floor"]))
    box = cert["region"]["box"]
    count, extra = 0, 0
    try:
        leaves = list(_tree_cells(tree, box["q_min"], box["q_max"]))
    except ValueError as exc:
        return CheckItem("coverage", False, str(exc))
    if len(leaves) != int(cov.get("covered_cells", -1)):
        return CheckItem("coverage", False, f"the tree has {len(leaves)} cells, the certificate says "
                                            f"{cov.get('covered_cells')} covered")
    for lo, hi in leaves:
        todo, budget = [(lo, hi)], CELL_REFINEMENTS
        while todo:
            a, b = todo.pop()
            ok, k = prover.prove(a, b)
            if ok:
                continue
            if budget == 0:
                centre = [float((x + y) / 2) for x, y in zip(lo, hi)]
                return CheckItem("coverage", False, f"cell {count + 1} of {len(leaves)} (centre "
                                                    f"{np.round(centre, 6).tolist()}) not confirmed after "
                                                    f"{CELL_REFINEMENTS} bisections: N ≻ 0 or σ_min(J) ≥ σ̲ fails "
                                                    "there, or the checker's mean-value ball bound is too weak "
                                                    "for it (unconfirmed, not refuted)")
            budget -= 1
            extra += 1
            mid = (a[k] + b[k]) / 2
            todo += [(a, b[:k] + [mid] + b[k + 1:]), (a[:k] + [mid] + a[k + 1:], b)]
        count += 1
        if progress:
            progress("check", count, len(leaves))
    return CheckItem("coverage", True, f"every one of the {counted(count, 'cell')} of the box proven again by ball arithmetic "
                                       f"({extra} extra bisections): N ≻ 0 and σ_min(J) ≥ σ̲ on the whole box")


def check_certificate(certificate: dict, robot, gains, inputs: dict | None, claims: Claims | None, *,
                      full: bool = False, progress=None) -> CheckResult:
    """Re-check a certificate (module docstring).

    Parameters
    ----------
    certificate : dict
        The certificate JSON (as loaded; its structure already validated).
    robot, gains
        Built from the config the certificate names (``flexcert.reports.config``).
    inputs : dict or None
        The input files' fresh hashes (``flexcert.reports.config.input_files``).
    claims : Claims or None
        What the config asks to be certified (controller, implemented loop, box).
    full : bool
        Also prove every cell of a box coverage again.
    progress : callable, optional
        ``progress("check", done, total)`` after each cell.

    Returns
    -------
    CheckResult
    """
    checks = [_inputs_item(certificate, inputs), _gains_item(certificate, gains), _claims_item(certificate, claims),
              _verdict_item(certificate)]
    Q = None
    claimed = certificate["verdict"] != "not-certified"            # a refusal claims nothing
    if claimed and claims is not None and has_cascade_certificate(claims.controller):
        items, Q = _lyapunov_items(certificate, robot, gains)       # an SP certificate has no P: its loop's proof only
        checks += items
        if Q is not None and all(c.passed for c in items):
            checks.append(_printed_items(certificate, robot, gains, np.asarray(certificate["matrices"]["P"], float)))
            checks.append(_cell_centres_item(certificate, robot, gains, Q))
    if claimed and claims is not None and claims.implemented and certificate.get("implemented"):
        checks.append(_implemented_evidence_item(certificate, robot, gains, claims))
    checks.append(_statements_item(certificate, claims))
    if full:
        checks.append(_coverage_item(certificate, robot, gains, Q, progress))
    scope = ("inputs, gains, the config's claims, verdict, P, Q, the LMI blocks at the critical samples, γ, the "
             "printed matrices, the cell centres, the implemented loop at the corners, the guarantees' statements"
             + (", and the coverage again (every cell of a box; the premise of a global one)" if full else
                "; the box coverage's cells only with full=True (--full)")
             + "; not re-checked: the implemented loop's cells and the region of attraction")
    return CheckResult(all(c.passed for c in checks), checks, scope)

