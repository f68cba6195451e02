"""HTML and PDF reports, rendered from the certificate JSON alone."""

from __future__ import annotations

import json
import re
import tempfile
from pathlib import Path

import jinja2
import numpy as np

from flexcert.sim import InputError

from .figures import report_figures

__all__ = ["REPORT_FORMATS", "load_certificate", "render_html", "render_pdf", "ASSUMPTIONS"]

REPORT_FORMATS = ("flexcert-certificate/1",)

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
    if d["format"] not in REPORT_FORMATS:
        raise InputError("certificate.format", f"expected {' or '.join(REPORT_FORMATS)}, got {d['format']!r}")
    for key in ("certified", "coverage", "conditions", "matrices", "region", "solver", "robot", "gains"):
        if key not in d:
            raise InputError(f"certificate.{key}", "missing")
    return d


def _fmt(x):
    return "—" if x is None else f"{x:.6g}"


def _vec(v):
    return "[" + ", ".join(_fmt(x) for x in np.asarray(v, dtype=float).reshape(-1)) + "]"


def _mat(M):
    M = np.atleast_2d(np.asarray(M, dtype=float))
    return "\n".join("  ".join(f"{x:>12.6g}" for x in row) for row in M)


_TYP_SPECIAL = re.compile(r"([\\#$*_`<>@\[\]~=/+-])")


def _typ(text) -> str:
    """Escape text for Typst markup (newlines become line breaks)."""
    s = _TYP_SPECIAL.sub(r"\\\1", str(text))
    return s.replace("\n", " \\ ")


def _environment() -> jinja2.Environment:
    env = jinja2.Environment(loader=jinja2.PackageLoader("flexcert.reports", "templates"), autoescape=jinja2.select_autoescape(["html.j2"]),
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    env.filters.update(vec=_vec, mat=_mat, typ=_typ)
    return env


class _Obj(dict):
    """A dict whose keys read as attributes in templates (``d.region.samples``)."""

    def __getattr__(self, name):
        try:
            val = self[name]
        except KeyError:
            raise AttributeError(name) from None
        return _wrap(val)


def _wrap(val):
    if isinstance(val, dict) and not isinstance(val, _Obj):
        return _Obj(val)
    if isinstance(val, list):
        return [_wrap(v) for v in val]
    return val


def _context(d: dict, figures) -> dict:
    conds = sorted(d["conditions"], key=lambda c: c["passed"] or not c["in_verdict"])  # failed first, stable
    P, Q = d["matrices"].get("P"), d["matrices"].get("Q")
    return {"d": _wrap(d), "verdict": "CERTIFIED" if d["certified"] else "NOT CERTIFIED",
            "conditions": _wrap(conds), "figures": figures, "assumptions": ASSUMPTIONS,
            "eig_P": np.linalg.eigvalsh(np.asarray(P)).tolist() if P else [],
            "eig_Q": np.linalg.eigvalsh(np.asarray(Q)).tolist() if Q else [],
            "show_matrices": bool(P) and len(P) <= 6}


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
