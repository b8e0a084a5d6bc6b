"""Shared fixtures: the paper's case studies and one solver for the session."""

from __future__ import annotations

import numpy as np
import pytest

from graspopt import ContactModel, ContactSynthesizer, Sphere, Task

PAPER_MASS_KG = 5.0 / 9.81


@pytest.fixture(scope="session")
def synthesizer() -> ContactSynthesizer:
    return ContactSynthesizer()


@pytest.fixture(scope="session")
def paper_sphere() -> Sphere:
    return Sphere(0.05, PAPER_MASS_KG)


@pytest.fixture(scope="session")
def soft() -> ContactModel:
    return ContactModel("soft", mu=0.9, torsion_m=0.005, safety=1.25)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


CASE1 = Task(force_N=[0.0, 10.0, 0.0])
CASE2 = Task()
