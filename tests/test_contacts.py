"""Contact models (numeric): cones, margins, the closed-form squeeze."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONTACT_MODELS as MODELS
from conftest import random_normals as _random_normals

from graspopt import ContactModel, ProblemError


@pytest.mark.parametrize("model", MODELS[1:], ids=lambda m: f"{m.kind}-{m.limit_surface}")
def test_min_squeeze_is_the_smallest_feasible_step(model, rng):
    m = 300
    n = _random_normals(rng, m)
    x0 = rng.standard_normal((m, model.n_vars))
    lam = np.zeros((m, model.n_vars))
    lam[:, :3] = -n * rng.uniform(0.5, 2, (m, 1))  # a pure push: strictly inside every cone
    s = model.min_squeeze(x0, lam, n)
    assert np.all(np.isfinite(s)) and np.all(s >= 0)

    def viol(scale):
        f, t = model.split(x0 + scale[:, None] * lam, n)
        return model.cone_violation(f, t, n)

    assert np.all(viol(s * (1 + 1e-9) + 1e-12) <= 1e-9)
    inside = s > 1e-9
    assert np.all(viol(s * (1 - 1e-6))[inside] > 0)


def test_effective_model():
    assert ContactModel("hard", mu=0.0).effective_kind == "frictionless"
    assert ContactModel("soft", mu=0.5, torsion_m=0.0).effective_kind == "hard"
    assert ContactModel("soft", mu=0.9, torsion_m=0.005, safety=1.5).mu_eff == pytest.approx(0.6)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"kind": "glue"}, "contact.model"),
        ({"mu": -1.0}, "contact.mu"),
        ({"mu": float("inf")}, "contact.mu"),
        ({"torsion_m": -0.001}, "contact.torsion"),
        ({"safety": 0.5}, "contact.safety"),
        ({"limit_surface": "round"}, "contact.limit_surface"),
    ],
)
def test_bad_models_name_the_field(kwargs, field):
    with pytest.raises(ProblemError) as exc:
        ContactModel(**kwargs)
    assert exc.value.field == field


@pytest.mark.parametrize("model", MODELS, ids=lambda m: f"{m.kind}-{m.limit_surface}")
def test_least_forces_with_second_cones_lie_in_both_and_cost_no_less(model):
    """A pinch across a 40 mm box under its weight, contact 0's force also in a cone tilted 12 deg (a pad's)."""
    from graspopt.stage1.forces import least_forces

    P = np.array([[-0.02, 0.0, 0.0], [0.02, 0.0, 0.0]])
    N = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    w = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    t = np.radians(12.0)
    also = N.copy()
    also[0] = [-np.cos(t), 0.0, np.sin(t)]  # the pad's normal, turned towards +z
    one = least_forces(model, P, N, w, 0.04, 0.5)
    two = least_forces(model, P, N, w, 0.04, 0.5, also_normals=also)
    if model.effective_kind == "frictionless":  # its variable is the push along its own normal: no second cone
        assert two.status == one.status and np.allclose(two.forces_N, one.forces_N, atol=1e-9, equal_nan=True)
        return
    assert one.optimal and two.optimal
    for normals in (N, also):
        assert model.cone_violation(two.forces_N, two.torsions_Nm, normals).max() <= 1e-7
    assert model.cone_violation(one.forces_N[:1], one.torsions_Nm[:1], also[:1]).max() > 1e-3  # it was outside
    cost = lambda o: float(np.sum(o.forces_N**2))  # noqa: E731
    assert cost(two) >= cost(one) - 1e-9
    assert np.abs(two.forces_N.sum(axis=0) + w[:3]).max() <= 1e-9  # in equilibrium
