"""Shared test configuration: hypothesis profiles and cached paper objects.

Profiles (select with ``pytest --hypothesis-profile=NAME``):

* ``default`` -- derandomised, modest budgets; what CI runs.
* ``thorough`` -- many more examples, still derandomised.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "default", derandomize=True, deadline=None, print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "thorough", derandomize=True, deadline=None, max_examples=2000, print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("default")


@pytest.fixture(scope="session")
def paper():
    """The bundled paper scenario (built once per session)."""
    from mpccert import paper_scenario

    return paper_scenario()


@pytest.fixture(scope="session")
def paper_certificate(paper):
    """The paper scenario's certificate with the Lyapunov M_c."""
    return paper.certify()
