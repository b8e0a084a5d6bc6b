"""Stage 1 over random problems as a new user poses them (issue 10).

The distribution is benchmarks/stage1_random.py's (sphere or ellipsoid, 20-80 mm;
0.5-30 N; random forces and moments; soft, hard or frictionless contacts; safety
1.05-2; 2-4 contacts, 7 frictionless; force closure). Asserted: at most 1 %
``failed``; every ``success`` verified here (equilibrium, cones, surface,
distance, force closure by a linear program over inscribed cones), its forces
the optimum at its own contacts by the KKT conditions evaluated in numpy (every
contact set) and to 1e-6 by SCS (graspopt uses Clarabel; the best contact set
of each answer); every ``infeasible`` backed by what it says (mechanics
confirmed here for ``analytic``).
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from reference import convex_forces, kkt_residuals
from test_properties import expected_reason, independent_check

from graspopt import ContactSynthesizer
from graspopt.results import REASON_CODES

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from stage1_random import problems

#: the benchmark's first problems of the seed (measured: 73 success with 157 contact sets, 27 infeasible,
#: 0 failed); tests/test_properties.py draws 100 more, over five shapes
N_PROBLEMS = 100
SEED = 2026


@pytest.fixture(scope="module")
def answers():
    syn = ContactSynthesizer()
    return [(p, syn.synthesize(*p)) for p in problems(N_PROBLEMS, SEED)]


def test_at_most_one_percent_failed(answers):
    counts = Counter(r.status for _, r in answers)
    print("stage 1 on random problems:", dict(counts))
    assert counts["failed"] <= 0.01 * N_PROBLEMS, counts
    assert counts["success"] >= 0.6 * N_PROBLEMS, counts  # the rest is infeasible by mechanics (below)


def test_every_success_passes_the_independent_checks(answers):
    for (shape, task, model, opts), r in answers:
        if r.found:
            assert expected_reason(shape, task, model, opts) is None
            for c in r.candidates:
                independent_check(shape, task, model, opts, c)


def test_forces_are_the_optimum_at_their_own_contacts(answers):
    """The KKT conditions in numpy with the multiplier graspopt reports (sufficient for the convex problem: every
    contact set), and SCS's optimum of the fixed-contact SOCP (the best set of each answer: a check of the check)."""
    worst = {"objective": 0.0, "kkt": 0.0}
    for (shape, task, model, _), r in answers:
        w, L = task.external_wrench(shape.mass_kg), shape.characteristic_length
        for c in r.candidates:
            assert c.force_status == "optimal"
            kkt = kkt_residuals(c.points_m, c.normals, c.forces_N, c.torsions_Nm, model, w, L, c.equilibrium_multiplier)
            worst["kkt"] = max(worst["kkt"], kkt.worst())
            assert kkt.worst() <= 1e-7, kkt
        if r.found:
            c = r.best
            _, _, obj_ref = convex_forces(c.points_m, c.normals, model, w, L)
            worst["objective"] = max(worst["objective"], abs(c.objective - obj_ref) / obj_ref)
            assert c.objective == pytest.approx(obj_ref, rel=1e-6)
    print("worst relative objective gap to SCS, worst KKT residual:", worst)


def test_every_infeasible_answer_is_backed_by_what_it_says(answers):
    for (shape, task, model, opts), r in answers:
        if r.status == "success":
            assert r.proof == ""
            continue
        assert r.candidates == [] and r.message and r.reason_code in REASON_CODES
        reason = expected_reason(shape, task, model, opts)
        if r.status == "failed":
            assert reason is None and r.proof == "none"
        elif reason is not None:
            assert (r.reason_code, r.proof) == (reason[0], "analytic")
        else:
            assert r.proof in ("certificate", "none"), r.proof


def test_warm_solves_agree_with_cold_ones(answers):
    """A second solve of the same problem (problem built, same seed) gives the same answer."""
    syn = ContactSynthesizer()
    picked = [(p, r) for p, r in answers if r.found][:8]
    for p, r in picked:
        again = syn.synthesize(*p)
        assert again.status == "success"
        np.testing.assert_allclose(again.best.objective, r.best.objective, rtol=1e-9)
