"""Shared test configuration: hypothesis profiles and cached paper objects.

Profiles (select with ``pytest --hypothesis-profile=NAME``):

* ``default`` -- derandomised, 50 examples per property unless a test sets
  its own budget; what CI runs.  (Hypothesis' own default is 100: halving it
  took test_claims from 41 s to 19 s of the suite, and every falsification
  test still finds its counterexample at this budget.)
* ``thorough`` -- 2000 examples, still derandomised: the full budget, run
  separately (``python -m pytest --hypothesis-profile=thorough``).
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "default", derandomize=True, deadline=None, max_examples=50, print_blob=True,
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


# Module fixtures that cost seconds: under `--dist loadgroup` (README's test command) every test of a
# module that uses one of them goes to the same xdist worker, so the fixture is built once, not once
# per worker.  Measured (2 workers): each of these was set up on both workers, 2-4 s each time.
SHARED_FIXTURES = ("cluster", "small_paper_audit", "short_runs", "run_rest", "run_small", "runs")


def pytest_collection_modifyitems(config, items):
    for item in items:
        uses = any(f in getattr(item, "fixturenames", ()) for f in SHARED_FIXTURES)
        if uses and not item.get_closest_marker("xdist_group"):
            # one group per module (the fixtures are module-scoped): all of a module's users together
            item.add_marker(pytest.mark.xdist_group(f"{item.module.__name__}:shared-fixtures"))
