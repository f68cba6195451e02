"""The guarantees as structured statements (verify/statements.py): what each says, how the JSON and the report
carry it, and that a report typesets them from their structure, never by parsing the sentence."""

import copy
import json

import numpy as np
import pytest

from flexcert import sim, verify
from flexcert.reports import render
from flexcert.verify.statements import Formula, Statement

from helpers import table1_gains

BOX_KINDS = ["lyapunov-decrease", "region-of-attraction", "passivity", "error-bound", "torque-error-gain",
             "torque-error-gain-from-rest", "task-inertia-bounds"]


@pytest.fixture(scope="module")
def box_certificate():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet([900.0, 900.0], [60.0, 60.0], [45.24] * 2, [-7209.0, -3876.0])
    cert = verify.certify(robot, gains, verify.Box([-0.6, 0.6], [0.9, 2.2], samples=200))
    assert cert.verdict == "certified" and cert.coverage == "box"
    return cert


@pytest.fixture(scope="module")
def global_certificate():
    cert = verify.certify(sim.SingleJoint(2.5, 49.05, 12000.0, 0.5), table1_gains())
    assert cert.verdict == "certified" and cert.coverage == "global"
    return cert


def test_a_box_certificate_states_each_guarantee_once_in_order(box_certificate):
    assert [g.kind for g in box_certificate.guarantees] == BOX_KINDS


def test_a_global_certificate_states_ugas(global_certificate):
    kinds = [g.kind for g in global_certificate.guarantees]
    assert kinds[0] == "ugas" and "region-of-attraction" not in kinds and "lyapunov-decrease" not in kinds
    assert global_certificate.guarantees[0].text.startswith("UGAS: the closed loop (22)-(23)")


def test_a_statement_reads_as_its_title_and_its_words_and_formulas():
    st = Statement("passivity", "Passivity", ("for ẋ_d = 0: ", Formula("a ≤ b", "$a <= b$"), "."))
    assert st.sentence == "for ẋ_d = 0: a ≤ b." and st.text == "Passivity: for ẋ_d = 0: a ≤ b."
    d = st.to_dict()
    assert d["parts"] == [{"text": "for ẋ_d = 0: "}, {"plain": "a ≤ b", "typst": "$a <= b$"}, {"text": "."}]
    assert d["text"] == st.text and d["display"] is None and d["values"] == {}


def test_the_json_carries_the_sentences_and_the_statements_that_make_them(box_certificate):
    d = json.loads(json.dumps(box_certificate.to_dict()))
    assert d["format"] == "flexcert-certificate/4"
    assert d["guarantees"] == [s["text"] for s in d["statements"]]
    for s in d["statements"]:
        words = "".join(p["plain"] if "plain" in p else p["text"] for p in s["parts"])
        assert s["text"] == f"{s['title']}: {words}"
    gain = next(s for s in d["statements"] if s["kind"] == "torque-error-gain")
    assert gain["values"]["gamma"] == d["gamma"] and f"γ = {d['gamma']:.6g} " in gain["text"]
    assert gain["display"]["typst"].startswith("$gamma = sqrt(")


def test_the_bounds_printed_are_the_certificates_numbers(box_certificate):
    by_kind = {g.kind: g for g in box_certificate.guarantees}
    rest = box_certificate.margins["gamma_at_rest"]["value"]
    assert by_kind["torque-error-gain-from-rest"].values == {"gamma_rest": rest}
    assert f"γ_rest = {rest:.6g} " in by_kind["torque-error-gain-from-rest"].text
    c_star = box_certificate.attraction.c_star
    assert by_kind["region-of-attraction"].values["c_star"] == c_star and f"c* = {c_star:.6g} J" in \
        by_kind["region-of-attraction"].text
    lam1, lam2 = box_certificate.region["lambda_1"], box_certificate.region["lambda_2"]
    assert by_kind["task-inertia-bounds"].values == {"lambda_1": lam1, "lambda_2": lam2}


def test_the_report_typesets_each_formula_from_its_statement(box_certificate):
    d = json.loads(json.dumps(box_certificate.to_dict()))
    rows = render._guarantees(d)
    assert [r["head"] for r in rows] == [s["title"] for s in d["statements"]]
    for row, st in zip(rows, d["statements"]):
        assert row["text"] == st["text"].removeprefix(st["title"] + ": ")
        for part in st["parts"]:
            if "typst" in part:
                assert part["typst"] in row["typst"] and part["plain"] not in row["typst"]
        assert row["display"] == (st["display"] or {}).get("typst")


def test_the_report_does_not_read_the_title_to_find_a_formula(box_certificate):
    """A statement renamed (or a new kind) keeps its formulas: they come from its parts, not from a table keyed
    by the first words of the sentence."""
    d = json.loads(json.dumps(box_certificate.to_dict()))
    passivity = next(s for s in d["statements"] if s["kind"] == "passivity")
    passivity["title"] = "Storage inequality"
    row = next(r for r in render._guarantees(d) if r["head"] == "Storage inequality")
    assert "integral_0^t" in row["typst"]


def test_a_certificate_before_format_4_is_printed_as_its_sentences(box_certificate):
    d = copy.deepcopy(json.loads(json.dumps(box_certificate.to_dict())))
    d["format"] = "flexcert-certificate/3"
    del d["statements"]
    rows = render._guarantees(d)
    assert [r["text"] for r in rows] == d["guarantees"] and all(r["head"] is None for r in rows)
    assert all("$norm(" not in r["typst"] for r in rows)          # no formula recovered from the words


def test_evidence_only_is_the_one_statement_of_a_samples_only_verdict():
    robot = sim.planar_2r(task="cartesian")
    gains = sim.GainSet(np.diag([900.0, 900.0]), np.diag([60.0, 60.0]), [45.24] * 2, [-7209.0, -3876.0])
    cert = verify.certify(robot, gains, verify.Box([-0.6, 0.6], [0.9, 2.2], samples=50), max_cells=1,
                          accept_samples=True)
    assert cert.verdict == "samples-only"
    assert [g.kind for g in cert.guarantees] == ["evidence-only"]
    assert cert.guarantees[0].text == ("Evidence only: every condition passed at the "
                                       f"{cert.region['samples']} sampled configurations; this is not a proof for the "
                                       "configurations between them, and no stability guarantee is given.")


def test_the_scope_is_typed_and_flattened_only_in_the_json(box_certificate):
    assert isinstance(box_certificate.scope, verify.Scope)
    assert box_certificate.to_dict()["scope"] == box_certificate.scope.to_dict()
    assert box_certificate.scope.configurations == "every configuration of the joint-space box q_min ≤ q ≤ q_max " \
                                                   "(2 joints)"


#: the typeset formulas as the report printed them before the statements (reports/render.py of 0b9a455), by hand
OLD_TYPST = {
    "‖e_x(t)‖ ≤ sqrt(2 V_c(0) / λ_min(K_d))": '$norm(e_x (t)) <= sqrt(2 V_c (0) \\/ lambda_"min" (K_d))$',
    "‖e_x(t)‖ ≤ γ ‖z₀‖": "$norm(e_x (t)) <= gamma norm(z_0)$",
    "‖e_x(t)‖ ≤ γ_rest ‖z₀‖": '$norm(e_x (t)) <= gamma_"rest" norm(z_0)$',
    "V_c(t) − V_c(0) ≤ ∫ ė_xᵀF_ext dt": '$V_c (t) - V_c (0) <= integral_0^t dot(e)_x^T F_"ext" dif s$',
}
OLD_DISPLAY = {
    "UGAS": "$dot(V)_c = -xi^T N(q) xi < 0 quad (xi != 0)$",
    "Lyapunov decrease": "$dot(V)_c = -xi^T N(q) xi < 0 quad (xi != 0, q in R)$",
    "Torque-error gain": '$gamma = sqrt(lambda_"max" (P_(z z)) \\/ lambda_"min" (K_d))$',
    "Task inertia bounds used by V_c": "$lambda_1 I prec.eq Lambda(q) prec.eq lambda_2 I$",
}


@pytest.mark.parametrize("which", ["box", "global"])
def test_each_formula_is_typeset_as_before(box_certificate, global_certificate, which):
    cert = box_certificate if which == "box" else global_certificate
    seen = 0
    for st in cert.to_dict()["statements"]:
        for p in st["parts"]:
            if "plain" in p:
                assert p["typst"] == OLD_TYPST[p["plain"]], p
                seen += 1
        if st["display"] is not None:
            assert st["display"]["typst"] == OLD_DISPLAY[st["title"]]
    assert seen == 4


def test_a_box_certificate_limits_each_guarantee_to_R(box_certificate):
    st = {g.kind: g for g in box_certificate.guarantees}
    assert st["passivity"].text.endswith(", while q stays in R.")
    assert st["error-bound"].text.endswith(" while q stays in R (in particular inside the region of attraction).")
    assert st["lyapunov-decrease"].display.plain.endswith("(ξ ≠ 0, q ∈ R)")
    assert st["lyapunov-decrease"].text.startswith("Lyapunov decrease: with F_ext = 0, V_c of (28) with the certified "
                                                    "P decreases at every state with q in the box R")


def test_a_global_certificate_states_its_bounds_for_all_time(global_certificate):
    st = {g.kind: g for g in global_certificate.guarantees}
    assert st["passivity"].text.endswith("V_c(t) − V_c(0) ≤ ∫ ė_xᵀF_ext dt.")
    assert st["error-bound"].text == "Error bound: ‖e_x(t)‖ ≤ sqrt(2 V_c(0) / λ_min(K_d)) for all t ≥ 0."
    assert st["ugas"].display.plain == "V̇_c = −ξᵀN(q)ξ < 0 (ξ ≠ 0)"


def _attraction(**changes):
    att = {"c_star": 2.5, "c_upper": 3.0, "target_q": [0.1, 1.2], "max_position_error": 0.05,
           "max_torque_error": None, "one_to_one": True, "reason": ""}
    return {**att, **changes}


@pytest.mark.parametrize("one_to_one, says", [
    (True, "converges to the target q_d (f is one-to-one on R)"),
    (False, "converges to an equilibrium with f(q) = x_d, ė = 0, z = ż = 0 in R (f is not proven one-to-one on R, "
            "so it may be another configuration with the same task coordinates)"),
])
def test_the_region_of_attraction_converges_to_the_target_only_where_f_is_one_to_one(one_to_one, says):
    said = verify.statements.guarantees("certified", True, coverage="box", samples=10, gamma=0.1, lambda_1=1.0,
                                        lambda_2=2.0, attraction=_attraction(one_to_one=one_to_one))
    roa = next(g for g in said if g.kind == "region-of-attraction")
    assert says in roa.text and roa.values == {"c_star": 2.5, "c_upper": 3.0}
    assert roa.text.startswith("Region of attraction: for the set point x_d = f(q_d), q_d = [0.1, 1.2], every "
                               "initial state with q(0) in R and V_c(0) < c* = 2.5 J stays in R")


def test_the_implemented_loop_is_never_said_to_be_ugas():
    imp = {"coverage": "box", "controller": "singular-perturbation", "time": "1000 Hz, delay 1", "margin": 0.01,
           "set_points": "every set point q of the joint-space box q_min ≤ q ≤ q_max (1 joints)",
           "plant_text": "stiffness × [0.8, 1.2]", "cells": 4}
    (only,) = verify.statements.guarantees("certified", False, coverage="box", samples=10, implemented=imp)
    assert only.kind == "implemented-loop" and "not UGAS" in only.text
    assert only.text.endswith("No UGAS, passivity or error bound is claimed for this controller.")
    assert "spectral radius ≤ 1 − 0.01" in only.text


@pytest.mark.parametrize("verdict", ["not-certified"])
def test_a_refusal_says_nothing(verdict):
    assert verify.statements.guarantees(verdict, True, coverage="box", samples=10) == ()
    assert verify.statements.guarantees(verdict, False, coverage="box", samples=10) == ()


def test_the_report_typesets_only_from_its_own_table(box_certificate):
    d = json.loads(json.dumps(box_certificate.to_dict()))
    gain = next(s for s in d["statements"] if s["kind"] == "torque-error-gain")
    next(p for p in gain["parts"] if "typst" in p)["typst"] = "$norm(e_x (t)) <= 0$"      # forged typeset forms
    gain["display"]["typst"] = "$gamma = 0$"
    gain["parts"][0]["typst"] = "*UGAS*"                                                  # on words
    row = next(r for r in render._guarantees(d) if r["head"] == "Torque-error gain")
    assert "<= 0" not in row["typst"] and "*UGAS*" not in row["typst"] and row["display"] != "$gamma = 0$"
    assert "$norm(e_x (t)) <= gamma norm(z_0)$" in row["typst"]


@pytest.mark.parametrize("proven, tail", [
    (True, "for every configuration (M constant)."),
    (False, "at any of the 7 sampled configurations (the maximum over those configurations; between them it is "
            "evidence, not a proof)."),
])
def test_gamma_from_rest_says_where_it_is_a_bound(proven, tail):
    where = "for every configuration (M constant)" if proven else "at any of the 7 sampled configurations"
    said = verify.statements.rest_gain_statement(0.25, where, proven)
    assert said.text == ("Torque-error gain from rest: starting at rest (q̇ = θ̇ = 0) on the target with torque error "
                         f"z₀, ‖e_x(t)‖ ≤ γ_rest ‖z₀‖ with γ_rest = 0.25 (m or rad per N m), {tail}")


@pytest.mark.parametrize("coverage, says", [
    ("global", "every configuration (joint-space task: J ≡ I, constant D_d)"),
    ("box", "every configuration of the joint-space box q_min ≤ q ≤ q_max (3 joints)"),
    ("samples", "the 40 sampled configurations of the box only: evidence, not a proof between samples"),
    ("none", "none: a condition before the LMI failed, so no configuration was certified"),
])
def test_the_scope_names_the_configurations_proven(coverage, says):
    assert verify.statements.continuous_scope(coverage, None, 40, 3).configurations == says


@pytest.mark.parametrize("lo, hi, says", [
    ([0.0, 1.0], [0.5, 1.0], "every set point q of the joint-space box q_min ≤ q ≤ q_max (2 joints)"),  # one fixed
    ([0.2, 1.0], [0.2, 1.0], "the set point q = [0.2, 1.0]"),
])
def test_the_implemented_set_points_are_the_box_unless_it_is_a_point(lo, hi, says):
    assert verify.statements.set_point_text(2, lo, hi, "box") == says
