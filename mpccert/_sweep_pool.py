r"""The per-process pool of heavy scenario objects shared by sweep points (used by :mod:`mpccert.sweeps`).

Building a point's scenario (:meth:`Scenario.updated`) validates it, and the
validation builds the reference (``sympy.lambdify`` of the position, its
derivatives and the yaw, about 0.2 s for the paper's trajectory, more than a
certificate costs) and evaluates it with the attitude, body rate and torque
on a grid over the run (0.1 to 0.25 s at h = 0.02).  A sweep over ``outer_loop.gamma`` does not change the
reference, so every point rebuilt the same object (measured in issue 14:
0.22 s of a 1.4 s closed-loop point, and 0.2 s per point in the client
before any task was sent).

The pool keeps each object under the scenario values it is built from
(:data:`DEPENDS`), and the mark that the grid check passed;
:meth:`ObjectPool.seed` hands them to a new scenario
*before* its validation (the ``prebuilt`` hook of
:func:`~mpccert.scenario.parse_scenario`), so the validation runs on the same
object the scenario would have built.  The objects are those
:class:`~mpccert.scenario.Scenario` builds (same constructors, same inputs),
so a point's numbers do not depend on the pool.  Each Dask worker process has
its own pool (a module global), filled by the first point it evaluates.
"""

from __future__ import annotations

import json
from collections import OrderedDict
from typing import Any

from .scenario import Scenario, parse_scenario

__all__ = ["ObjectPool", "POOL", "DEPENDS"]

DEPENDS: dict[str, tuple[tuple[str, str | None], ...]] = {
    "reference": (("reference", None), ("vehicle", "g"), ("vehicle", "drag")),
    "model": (("vehicle", "drag"), ("outer_loop", "gamma"), ("outer_loop", "h")),
    "polytope": (("outer_loop", "polytope"),),
    "margin": (("reference", None), ("vehicle", "g"), ("vehicle", "drag"), ("vehicle", "T_max"),
               ("outer_loop", "delta"), ("outer_loop", "h"), ("", "duration"), ("outer_loop", "horizon")),
    # not an object: the mark that the validation's check of the reference on the run's grid passed
    # (Scenario._validate); that check evaluates the reference and the vehicle on a grid set by
    # duration, h and horizon, so it is the same for every point that leaves these alone
    "reference_checked": (("reference", None), ("vehicle", None), ("", "duration"), ("outer_loop", "h"),
                          ("outer_loop", "horizon")),
}
"""Which scenario values (section, key; ``None``: the whole section) each pooled object is built from."""

_BUILT_BY_METHOD = ("reference", "model", "polytope", "margin")


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=float)


def dep_key(scenario: Scenario, what: str) -> str:
    """The pool key of ``what`` (``"reference"``, ...) for ``scenario``: the object's name and its inputs."""
    vals = []
    for section, key in DEPENDS[what]:
        vals.append(dict(scenario.section(section)) if key is None else scenario.section(section)[key])
    return what + ":" + _canonical(vals)


class ObjectPool:
    """A bounded pool (least recently used out first) of built scenario objects.

    Parameters
    ----------
    limit : int, optional
        Objects kept (default 64).

    Attributes
    ----------
    hits, builds : int
        Objects handed out from the pool, and objects built and added.
    """

    def __init__(self, limit: int = 64) -> None:
        self.limit = limit
        self._objects: OrderedDict[str, Any] = OrderedDict()
        self._bases: dict[str, Scenario] = {}
        self.hits = 0
        self.builds = 0

    def __len__(self) -> int:
        return len(self._objects)

    def clear(self) -> None:
        """Forget every object (and the parsed bases)."""
        self._objects.clear()
        self._bases.clear()

    def seed(self, scenario: Scenario) -> None:
        """Put into ``scenario``'s cache every pooled object whose inputs it shares."""
        for what in DEPENDS:
            k = dep_key(scenario, what)
            if k in self._objects and what not in scenario._cache:
                scenario._cache[what] = self._objects[k]
                self._objects.move_to_end(k)
                self.hits += 1

    def store(self, scenario: Scenario, *, build: bool = False) -> None:
        """Add ``scenario``'s built objects to the pool (``build``: build the missing ones first)."""
        for what in DEPENDS:
            if what not in scenario._cache:
                if not build or what not in _BUILT_BY_METHOD:
                    continue
                getattr(scenario, what)()
            k = dep_key(scenario, what)
            if k not in self._objects:
                self._objects[k] = scenario._cache[what]
                self.builds += 1
                while len(self._objects) > self.limit:
                    self._objects.popitem(last=False)

    def prime(self, scenario: Scenario) -> None:
        """Seed ``scenario`` from the pool, then build and pool what it still lacks (reference, model, polytope, margin)."""
        self.seed(scenario)
        self.store(scenario, build=True)

    def updated(self, base: Scenario, changes: dict[str, Any], *, source: str | None = None) -> Scenario:
        """``base.updated(changes)`` validated on pooled objects; the new objects join the pool."""
        scenario = base.updated(changes, source=source, prebuilt=self.seed)
        self.store(scenario)
        return scenario

    def base(self, base_dict: dict[str, Any], source: str) -> Scenario:
        """This process's parsed copy of a base scenario (parsed once per distinct base)."""
        key = _canonical(base_dict)
        if key not in self._bases:
            self._bases[key] = parse_scenario(base_dict, source=source, prebuilt=self.seed)
            self.store(self._bases[key])
        return self._bases[key]


POOL = ObjectPool()
"""This process's pool (each Dask worker process has its own)."""
