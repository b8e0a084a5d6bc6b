"""The cones as the optimisers pose them (CasADi): the polar form lands in the cone and round-trips."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import CONTACT_MODELS as MODELS
from conftest import random_normals as _random_normals

from graspopt.stage1.cones import casadi_polar, n_polar, to_polar


@pytest.mark.parametrize("model", MODELS, ids=lambda m: f"{m.kind}-{m.limit_surface}")
def test_polar_form_lands_inside_the_cone_and_round_trips(model, rng):
    m = 200
    n = _random_normals(rng, m)
    z = ca.SX.sym("z", n_polar(model))
    nn = ca.SX.sym("n", 3)
    f, t, _ = casadi_polar(model, z, nn, model.mu_eff, model.torsion_eff_m)
    fun = ca.Function("w", [z, nn], [f, t])
    for i in range(m):
        zi = np.concatenate([[rng.uniform(0, 3)], rng.standard_normal(n_polar(model) - 1)])[: n_polar(model)]
        if n_polar(model) > 1:
            v = zi[1:4] - (zi[1:4] @ n[i]) * n[i]
            zi[1:4] = v / max(1.0, np.linalg.norm(v) * 1.01) * rng.uniform(0, 1)
            if n_polar(model) == 5:
                zi[4] = rng.uniform(-1, 1) * np.sqrt(max(0.0, 1 - zi[1:4] @ zi[1:4]))
        fi, ti = fun(zi, n[i])
        fi, ti = np.asarray(fi).ravel(), float(ti)
        assert model.cone_violation(fi, np.array(ti), n[i]) <= 1e-12
        x = np.concatenate([fi, [ti]])[: model.n_vars] if model.n_vars > 1 else np.array([-fi @ n[i]])
        back = to_polar(model, x, n[i], model.mu_eff, model.torsion_eff_m)
        np.testing.assert_allclose(back[0], zi[0], atol=1e-12)
