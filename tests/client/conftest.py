"""Fixtures for the client tests: a Client on the session's live stack and one small finished study.

YADE work is kept tiny (300 particles, 3 % axial strain): the study below runs two
cases sharing one specimen, and every later submission of the same physics (the CLI
tests, the examples) is answered from the cache.
"""

from __future__ import annotations

import pytest

from client.api import Client
from tests.stack import TOKEN

N_PARTICLES = 300
AXIAL_STRAIN_MAX = 0.03
SMALL_BASE = {"n_particles": N_PARTICLES, "confining_pressure_kpa": 99, "axial_strain_max": AXIAL_STRAIN_MAX}
FIG2_SPEC = {"name": "client-fig2-small", "kind": "triaxial", "base": SMALL_BASE,
             "sweep": {"grid": {"beta_r": [0.0, 0.2]}}}
TRIAXIAL_VARIABLES = ["deviatoric_stress", "volumetric_strain", "mean_stress", "porosity",
                      "coordination_number", "inertial_number", "unbalanced_force"]


@pytest.fixture
def gl(stack):
    """A client of the live stack with quick retries."""
    with Client(stack.url, TOKEN, retries=2, backoff=0.05, backoff_max=0.2) as client:
        yield client


@pytest.fixture(scope="session")
def done_study(stack) -> dict:
    """The small Fig 2 study (β_r 0 and 0.2), submitted once and finished."""
    with Client(stack.url, TOKEN) as client:
        study = client.submit(FIG2_SPEC)
        return client.wait(study["id"], progress=False, interval=0.5, timeout=600)


def small_spec(name: str, **base) -> dict:
    """A one-case study of the small size; ``base`` overrides (e.g. a distinct seed to force a real run)."""
    return {"name": name, "kind": "triaxial", "base": {**SMALL_BASE, **base}}
