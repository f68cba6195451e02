"""HTML and PDF reports, rendered from the certificate JSON alone."""

from __future__ import annotations

import json
import re
import tempfile
from pathlib import Path

import jinja2
import numpy as np

from flexcert.sim import InputError
from flexcert.verify.checker import recorded_plugins
from flexcert.verify.statements import FORMULAS

from .figures import report_figures

__all__ = ["REPORT_FORMATS", "DESIGN_FORMAT", "design_certificate", "load_certificate", "render_html", "render_pdf", "verdict_text", "ASSUMPTIONS"]

REPORT_FORMATS = ("flexcert-certificate/1", "flexcert-certificate/2", "flexcert-certificate/3",
                  "flexcert-certificate/4")
#: the JSON of ``flexcert design``: the search, and the certificate of the gains it returned
DESIGN_FORMAT = "flexcert-design/1"

ASSUMPTIONS = [
    "Model (1)-(3): rigid links, joint elasticity K(θ − q) with K, B diagonal and positive; τ, τ̇ and τ_ext measured.",
    "Torque dynamics with the compensation (6): B K⁻¹ τ̈ + τ = u (the paper's (5) and (8) print τ̇).",
    "Closed loop (22) uses the velocity error: (μ + D_d) ė_x with ė_x = ẋ − ẋ_d (the paper prints ẋ).",
    "A = [[0, I], [−(K_t + K B⁻¹), −K_s]] in w = (z, ż) (the paper's §V-A swaps the lower blocks).",
    "N = [[D_d, −½J⁻ᵀE₁ᵀ], [−½E₁J⁻¹, ½Q]]; N ≻ 0 ⇔ JᵀD_dJ ≻ ½E₁ᵀQ⁻¹E₁ (the paper prints Q and ¼Q⁻¹).",
    "Sufficient for the torque loop: K_s ≻ 0 and K_t + K B⁻¹ ≻ 0; K_t may be negative (the paper asks K_t ≻ 0).",
    "The decoupling controller (11) needs τ̈_d, so x_d ∈ C⁴ and τ_ext ∈ C¹ (the paper states x_d ∈ C²).",
    "Non-redundant task (m = n), J nonsingular on the region; for 6-D tasks position + ZYX Euler angles with the "
    "analytic Jacobian, Euler singularities treated as singular. Guarantees hold for trajectories that stay in the "
    "region unless the coverage is global.",
]

#: :data:`ASSUMPTIONS` typeset for the PDF (Typst markup with math), item by item
ASSUMPTIONS_TYPST = [
    "Model (1)–(3): rigid links, joint elasticity $K(theta - q)$ with $K$, $B$ diagonal and positive; $tau$, "
    "$dot(tau)$ and $tau_\"ext\"$ measured.",
    "Torque dynamics with the compensation (6): $B K^(-1) dot.double(tau) + tau = u$ (the paper's (5) and (8) print "
    "$dot(tau)$).",
    "Closed loop (22) uses the velocity error: $(mu + D_d) dot(e)_x$ with $dot(e)_x = dot(x) - dot(x)_d$ (the paper "
    "prints $dot(x)$).",
    "$A = mat(0, I; -(K_t + K B^(-1)), -K_s)$ in $w = (z, dot(z))$ (the paper's §V-A swaps the lower blocks).",
    "$N = mat(D_d, -1/2 J^(-T) E_1^T; -1/2 E_1 J^(-1), 1/2 Q)$; "
    "$N succ 0 <=> J^T D_d J succ 1/2 E_1^T Q^(-1) E_1$ "
    "(the paper prints $Q$ and $1/4 Q^(-1)$).",
    "Sufficient for the torque loop: $K_s succ 0$ and $K_t + K B^(-1) succ 0$; $K_t$ may be negative (the paper asks "
    "$K_t succ 0$).",
    "The decoupling controller (11) needs $dot.double(tau)_d$, so $x_d in C^4$ and $tau_\"ext\" in C^1$ (the paper "
    "states $x_d in C^2$).",
    "Non-redundant task ($m = n$), $J$ nonsingular on the region; for 6-D tasks position + ZYX Euler angles with the "
    "analytic Jacobian, Euler singularities treated as singular. Guarantees hold for trajectories that stay in the "
    "region unless the coverage is global.",
]


def load_certificate(path) -> dict:
    """Read a certificate JSON, checking its format version."""
    from .output import read_input

    raw = read_input(path, "certificate")
    try:
        d = json.loads(raw.decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError("certificate", f"not valid JSON: {exc}") from None
    if not isinstance(d, dict) or "format" not in d:
        raise InputError("certificate.format", "missing: not a flexcert certificate")
    if d["format"] == DESIGN_FORMAT:
        d = design_certificate(d)
    if d["format"] not in REPORT_FORMATS:
        raise InputError("certificate.format", f"expected {' or '.join(REPORT_FORMATS)}, got {d['format']!r}")
    for key in ("certified", "coverage", "conditions", "matrices", "region", "solver", "robot", "gains"):
        if key not in d:
            raise InputError(f"certificate.{key}", "missing")
    d.setdefault("verdict", "certified" if d["certified"] else "not-certified")   # format 1 had no verdict
    _check_structure(d)
    return d


def design_certificate(design: dict) -> dict:
    """The certificate of a ``flexcert design`` JSON, with the search attached as its ``design`` (what the report's
    Design section shows)."""
    cert = design.get("certificate")
    if not isinstance(cert, dict):
        raise InputError("certificate", "this design found no certified gain set, so it has no certificate")
    return {**cert, "design": {k: v for k, v in design.items() if k != "certificate"}}


_VERDICTS = ("certified", "not-certified", "samples-only")


def _check_structure(d: dict) -> None:
    """A JSON that is not a certificate at all is bad input (exit 2), before any check or rendering."""
    if d["verdict"] not in _VERDICTS:
        raise InputError("certificate.verdict", f"expected one of {', '.join(_VERDICTS)}, got {d['verdict']!r}")
    if not isinstance(d["certified"], bool):
        raise InputError("certificate.certified", f"expected true or false, got {d['certified']!r}")
    if not isinstance(d["coverage"], str):
        raise InputError("certificate.coverage", f"expected a string, got {d['coverage']!r}")
    if not isinstance(d["conditions"], list) or not all(isinstance(c, dict) and "name" in c and "passed" in c
                                                        for c in d["conditions"]):
        raise InputError("certificate.conditions", "expected a list of conditions with a name and passed")
    for key in ("matrices", "region", "solver", "robot", "gains"):
        if not isinstance(d[key], dict):
            raise InputError(f"certificate.{key}", f"expected a table, got {type(d[key]).__name__}")
    imp = d.get("implemented")
    if imp is not None and not (isinstance(imp, dict) and all(isinstance(imp.get(k), str)
                                                              for k in ("controller", "time", "coverage"))):
        raise InputError("certificate.implemented", "expected a table with controller, time and coverage (or null)")
    statements = d.get("statements")
    if statements is not None and not (isinstance(statements, list) and all(_is_statement(st) for st in statements)):
        raise InputError("certificate.statements", "expected a list of statements (kind, title, parts of text or "
                                                   "plain and typst, display)")
    plugins = (d.get("inputs") or {}).get("plugins") if isinstance(d.get("inputs"), dict) else None
    if recorded_plugins(plugins) is None:
        raise InputError("certificate.inputs.plugins", "expected a list of files with path and sha256")
    for name, M in d["matrices"].items():
        if M is not None and not (isinstance(M, list) and all(isinstance(r, list) and all(
                x is None or (isinstance(x, (int, float)) and not isinstance(x, bool)) for x in r) for r in M)):
            raise InputError(f"certificate.matrices.{name}", "expected a matrix of numbers (null for NaN)")


def _is_statement(st) -> bool:
    def part(p):
        return isinstance(p, dict) and (isinstance(p.get("text"), str) or (
            isinstance(p.get("plain"), str) and isinstance(p.get("typst"), str)))

    display = st.get("display") if isinstance(st, dict) else None
    return (isinstance(st, dict) and isinstance(st.get("kind"), str) and isinstance(st.get("title"), str)
            and isinstance(st.get("parts"), list) and all(part(p) for p in st["parts"])
            and (display is None or (isinstance(display, dict) and isinstance(display.get("plain"), str))))


def _num(x, fmt: str = "%.6g"):
    """A number as text; None (NaN or inf in the JSON) as a dash; a negative zero as 0."""
    return "—" if x is None else fmt % (x + 0.0)


def _vec(v, fmt: str = "%.6g"):
    return "[" + ", ".join(_num(x, fmt) for x in np.asarray(v, dtype=float).reshape(-1)) + "]"


def _rows(M, fmt: str = "%.4g"):
    """A matrix as rows of formatted entries (for the HTML and Typst matrix layouts)."""
    M = np.atleast_2d(np.asarray(M, dtype=float))
    return [[_num(x, fmt) for x in row] for row in M]


#: off-diagonal entries at most this fraction of the largest diagonal one make a matrix print as diag(...)
DIAGONAL_TOLERANCE = 1e-12


def _diagonal_text(M) -> str | None:
    """``diag[1, 2]`` for a square matrix whose off-diagonal entries are zero or rounding noise (with the largest
    off-diagonal magnitude when it is not exactly zero); None for any other matrix, or a 1×1 one, which prints as
    itself."""
    A = np.atleast_2d(np.asarray(M, dtype=float))
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 2 or not np.all(np.isfinite(A)):
        return None
    off = float(np.abs(A - np.diag(np.diag(A))).max())
    if off > DIAGONAL_TOLERANCE * float(np.abs(np.diag(A)).max()):
        return None
    return "diag" + _vec(np.diag(A), "%.4g") + ("" if off == 0 else f" (off-diagonal entries ≤ {off:.1e})")


def _typ_matrix(M) -> str:
    """A Typst math matrix of text entries (``mat(delim: "[", "1.2e+03", ...; ...)``); a diagonal one as
    ``diag[...]``."""
    diag = _diagonal_text(M)
    if diag is not None:
        return _typ(diag)
    rows = "; ".join(", ".join(f'"{x}"' for x in row) for row in _rows(M))
    return f'$display(mat(delim: "[", {rows}))$'


#: a plain-text subscript of one letter (K_s, e_x, τ_d, q_min) in the certificate's sentences, typeset in the PDF
_PLAIN_SUBSCRIPT = re.compile(r"(?<![\w])([A-Za-zα-ωΛΣ])_(min|max|ext|ideal|rest|[A-Za-z0-9])(?![\w])")


def _typ_sentence(text) -> str:
    """Escape a certificate sentence for Typst, typesetting its one-letter subscripts (``K_s`` → $K_s$)."""
    out, last = [], 0
    for m in _PLAIN_SUBSCRIPT.finditer(str(text)):
        sub = m.group(2) if len(m.group(2)) == 1 else f'"{m.group(2)}"'       # a word subscript is upright text
        out += [_typ(str(text)[last:m.start()]), f"${m.group(1)}_{sub}$"]
        last = m.end()
    return "".join(out + [_typ(str(text)[last:])])


_TYP_SPECIAL = re.compile(r"([\\#$*_`<>@\[\]~=/+-])")


def _typ(text) -> str:
    """Escape text for Typst markup (newlines become line breaks)."""
    s = _TYP_SPECIAL.sub(r"\\\1", str(text))
    return s.replace("\n", " \\ ")


def _environment() -> jinja2.Environment:
    env = jinja2.Environment(loader=jinja2.PackageLoader("flexcert.reports", "templates"),
                             autoescape=jinja2.select_autoescape(["html.j2"]), undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    env.filters.update(num=_num, vec=_vec, rows=_rows, typ=_typ, typmat=_typ_matrix, typs=_typ_sentence,
                       diag=_diagonal_text)
    return env


class _Obj(dict):
    """A dict whose keys read as attributes in templates (``d.region.samples``); a missing key reads as None."""

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return _wrap(self.get(name))


def _wrap(val):
    if isinstance(val, dict) and not isinstance(val, _Obj):
        return _Obj(val)
    if isinstance(val, list):
        return [_wrap(v) for v in val]
    return val


def _units(robot: dict) -> dict:
    """Units of the gains for the robot's task coordinates, from what its task declares: its named runs of
    coordinates (``coordinate_groups``) and which coordinates are angles (``angular``). A certificate of an
    earlier version without the runs: one run, angular for a joint-space task."""
    m = int(robot.get("task_dim") or robot.get("n") or 1)
    angular = set(robot.get("angular", range(m) if robot.get("task") != "cartesian" else ()))
    groups = robot.get("coordinate_groups")
    if not groups:                   # coordinates x₁…x_m, in runs of linear and angular ones
        groups = [[f"x{k + 1}", 1] for k in range(m)]
    runs, start = [], 0
    for label, count in groups:
        runs.append((label, all(k in angular for k in range(start, start + int(count)))))
        start += int(count)

    def unit(linear: str, rotary: str) -> str:
        if len(runs) == 1 or len({r for _, r in runs}) == 1:
            return rotary if runs[0][1] else linear
        return ", ".join(f"{rotary if r else linear} ({label})" for label, r in _merged(runs))

    return {"Kd": unit("N/m", "N m/rad"), "Dd": unit("N s/m", "N m s/rad"), "Ks": "1/s", "Kt": "1/s²",
            "K": "N m/rad", "B": "kg m²"}


def _merged(runs: list) -> list:
    """Adjacent runs of the same kind as one: ``[("orientation", True), ("self-motion joint", True)]`` →
    ``[("orientation, self-motion joint", True)]``."""
    out = []
    for label, rotary in runs:
        if out and out[-1][1] == rotary:
            out[-1] = (f"{out[-1][0]}, {label}", rotary)
        else:
            out.append((label, rotary))
    return out


def _guarantees(d: dict) -> list[dict]:
    """The guarantees as ``head``, ``text`` (the sentence, for the HTML), ``typst`` (the same sentence with its
    formulas typeset, for the PDF) and ``display`` (an equation after it, or None), from the certificate's
    structured ``statements``. A formula is typeset only through flexcert's own table
    (:data:`flexcert.verify.statements.FORMULAS`), whatever typeset form the JSON holds, and words are always
    escaped; a formula the table does not know is printed as its plain text. A certificate before format 4 has
    only the sentences: they are printed as they are (a sentence is never parsed for its formulas)."""
    statements = d.get("statements")
    if statements is None:
        return [{"head": None, "text": str(g), "typst": _typ_sentence(g), "display": None}
                for g in d.get("guarantees") or []]

    def typeset(plain: str) -> str:
        return FORMULAS.get(plain) or _typ_sentence(plain)

    out = []
    for st in statements:
        parts = st.get("parts") or []
        text = "".join(p["plain"] if "plain" in p else p["text"] for p in parts)
        typst = "".join(typeset(p["plain"]) if "plain" in p else _typ_sentence(p["text"]) for p in parts)
        display = st.get("display")
        out.append({"head": st["title"], "text": text, "typst": typst,
                    "display": None if display is None else typeset(display["plain"])})
    return out


def _lmi_sentence(solver: dict) -> str:
    status = solver.get("status")
    if status == "not_run":
        return "The LMI was not solved: " + (solver.get("message") or "an earlier condition failed").removeprefix(
            "not run: ") + "."
    from flexcert.sim import counted

    name = " ".join(str(x) for x in (solver.get("solver"), solver.get("solver_version")) if x)
    rounds = solver.get("iterations")
    parts = [f"status {status}"] + ([counted(rounds, "constraint-generation round")] if isinstance(rounds, int) else [])
    parts.append(counted(len(solver.get("critical") or []), "critical sample"))
    return f"Solver {name or '(unnamed)'}: {', '.join(parts)}."


_TONE = {"certified": "ok", "samples-only": "amber", "not-certified": "fail"}


def _verdict(d: dict) -> str:
    return d.get("verdict") or ("certified" if d["certified"] else "not-certified")


def verdict_text(d: dict) -> str:
    """The banner's words: CERTIFIED, NOT CERTIFIED, or that the conditions passed at samples only."""
    verdict = _verdict(d)
    if verdict == "samples-only":
        return f"PASSED AT {d['region'].get('samples', '?')} SAMPLES — NOT A PROOF"
    return "CERTIFIED" if verdict == "certified" else "NOT CERTIFIED"


def _context(d: dict, figures) -> dict:
    conds = sorted(d["conditions"], key=lambda c: c["passed"] or not c.get("in_verdict", True))  # failed first
    P, Q = d["matrices"].get("P"), d["matrices"].get("Q")
    return {"d": _wrap(d), "verdict": verdict_text(d), "tone": _TONE[_verdict(d)],
            "conditions": _wrap(conds), "figures": figures, "assumptions": ASSUMPTIONS,
            "assumptions_typst": ASSUMPTIONS_TYPST, "units": _units(d["robot"]),
            "guarantees": _wrap(_guarantees(d)), "lmi_sentence": _lmi_sentence(d.get("solver") or {}),
            "eig_P": np.linalg.eigvalsh(np.asarray(P)).tolist() if P else [],
            "eig_Q": np.linalg.eigvalsh(np.asarray(Q)).tolist() if Q else [],
            "show_matrices": bool(P) and len(P) <= 8,
            "spec_rows": _spec_rows(d["gains"].get("spec")),
            "versions_text": ", ".join(f"{k} {v}" for k, v in (d.get("versions") or {}).items())}


def _spec_rows(spec) -> list[dict]:
    """The tuning spec as table rows (loop, quantity, value)."""
    if not spec:
        return []
    rows = []
    for loop in ("impedance", "torque"):
        for key, val in (spec.get(loop) or {}).items():
            if val is not None and val is not False:
                rows.append({"loop": loop, "key": key, "value": _vec(val) if isinstance(val, list) else str(val)})
    for key in ("nominal_q", "rate_hz"):
        if spec.get(key) is not None:
            rows.append({"loop": "—", "key": key, "value": _vec(spec[key]) if isinstance(spec[key], list) else
                         _num(spec[key])})
    return rows


def render_html(d: dict) -> str:
    """One self-contained HTML page (inline CSS and SVG figures, no network)."""
    return _environment().get_template("report.html.j2").render(**_context(d, report_figures(d)))


def render_pdf(d: dict, figure_dir: Path | None = None) -> bytes:
    """A PDF typeset with Typst: same sections, equations, page numbers, vector figures.

    With ``figure_dir`` the SVG figures are also left there.
    """
    import typst

    figures = report_figures(d)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for f in figures:
            f["file"] = f"fig_{f['key']}.svg"
            (tmp / f["file"]).write_text(f["svg"])
            if figure_dir is not None:
                (Path(figure_dir) / f["file"]).write_text(f["svg"])
        src = tmp / "report.typ"
        src.write_text(_environment().get_template("report.typ.j2").render(**_context(d, figures)))
        return typst.compile(str(src))
