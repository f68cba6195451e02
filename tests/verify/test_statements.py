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
    c_star = box_certificate.attraction["c_star"]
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
