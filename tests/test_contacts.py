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
