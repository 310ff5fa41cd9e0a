"""mpccert: stability certificates for the cascade MPC of quadcopters.

Computes, for a user's own design, every quantity of the stability proof of
Izadi et al., "High-Performance Trajectory Tracking MPC for Quadcopters with
Coupled Time-Varying Constraints and Stability Proofs", and checks every
hypothesis.  See ``docs/`` for the theory and the conventions.

The top-level namespace is deliberate (docs/design.md, "The public
namespace"): the entry points, the types a user builds a design from, the
result types the entry points return, and every error.  Helpers
stay in their modules: ``mpccert.constraints.lemma2_bounds``,
``mpccert.layout.to_block``, ``mpccert.polytope.dodecahedron``,
``mpccert.stability.sdp_mc``, ...
"""

from __future__ import annotations

from .audit import ClaimResult, audit
from .cascade import AttitudeGains, CascadeError, CascadeResult, InitialCondition, simulate_cascade
from .certificate import Certificate, Check, Tolerances, certify
from .errors import (
    CertificateError,
    SingularAttitudeError,
    DimensionError,
    ExpressionError,
    InfeasibleReferenceError,
    InvalidParameterError,
    MpcCertError,
    NonFiniteError,
    NotMarginallyStableError,
    ScenarioError,
    SolverError,
    SweepEngineError,
    SweepError,
    UncontrollableError,
)
from .margin import HGammaCondition, HGammaGrid, RhoEnclosure, ThrustMargin, hgamma_grid
from .model import OuterLoopModel
from .mpc import CONTROLLERS, MPCStep, TrackingMPC
from .polytope import Polytope, polytope_by_name
from .quadrotor import QuadrotorParameters
from .reference import FlatReference
from .report import Report, write_report
from .rigorous import RigorousProof
from .scenario import Scenario, load_scenario, paper_scenario
from .simulate import SimulationResult, simulate_outer_loop
from .sweeps import PlantDisturbance, SweepResult, load_sweep, sweep
from .trajectories import PolynomialReference

__version__ = "0.1.0"

__all__ = [
    # entry points
    "audit",
    "certify",
    "hgamma_grid",
    "load_scenario",
    "load_sweep",
    "paper_scenario",
    "polytope_by_name",
    "simulate_cascade",
    "simulate_outer_loop",
    "sweep",
    "write_report",
    # what a design is built from
    "AttitudeGains",
    "CONTROLLERS",
    "FlatReference",
    "InitialCondition",
    "OuterLoopModel",
    "PlantDisturbance",
    "PolynomialReference",
    "Polytope",
    "QuadrotorParameters",
    "Scenario",
    "ThrustMargin",
    "Tolerances",
    "TrackingMPC",
    # results
    "CascadeResult",
    "Certificate",
    "Check",
    "ClaimResult",
    "HGammaCondition",
    "HGammaGrid",
    "MPCStep",
    "Report",
    "RhoEnclosure",
    "RigorousProof",
    "SimulationResult",
    "SweepResult",
    # errors (mpccert.errors)
    "CascadeError",
    "SingularAttitudeError",
    "CertificateError",
    "DimensionError",
    "ExpressionError",
    "InfeasibleReferenceError",
    "InvalidParameterError",
    "MpcCertError",
    "NonFiniteError",
    "NotMarginallyStableError",
    "ScenarioError",
    "SolverError",
    "SweepEngineError",
    "SweepError",
    "UncontrollableError",
    "__version__",
]
