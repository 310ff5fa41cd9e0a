"""mpccert: stability certificates for the cascade MPC of quadcopters.

Computes, for a user's own design, every quantity of the stability proof of
Izadi et al., "High-Performance Trajectory Tracking MPC for Quadcopters with
Coupled Time-Varying Constraints and Stability Proofs", and checks every
hypothesis.  See ``docs/`` for the theory and the conventions.
"""

from __future__ import annotations

from .certificate import Certificate, Check, Tolerances, certify
from .constraints import InputSetBounds, RhoStar, input_set_bounds, lemma2_bounds, lemma3_bounds, rho_star
from .errors import (
    CertificateError,
    DimensionError,
    ExpressionError,
    InfeasibleReferenceError,
    InvalidParameterError,
    MpcCertError,
    MpcCertWarning,
    NonFiniteError,
    NotMarginallyStableError,
    ScenarioError,
    SolverError,
    UncontrollableError,
)
from .layout import block_to_per_axis, per_axis_to_block, to_block
from .margin import HGammaCondition, HGammaGrid, RhoEnclosure, ThrustMargin, hgamma_condition, hgamma_grid
from .model import OuterLoopModel
from .polytope import (
    InscribedCube,
    Polytope,
    cube,
    dodecahedron,
    icosahedron,
    maximize_inscribed_cube,
    octahedron,
    polytope_by_name,
    sphere_polytope,
)
from .cascade import CascadeResult, simulate_cascade
from .mpc import CONTROLLERS, MPCStep, TrackingMPC
from .quadrotor import QuadrotorParameters
from .reference import FlatReference
from .report import write_report
from .rigorous import RigorousProof
from .scenario import Scenario, controller_certificate, load_scenario, paper_scenario
from .sweeps import PlantDisturbance, SweepResult, load_sweep, sweep
from .simulate import SimulationResult, initial_error_at_rest, simulate_outer_loop
from .stability import (
    Controllability,
    MarginalStability,
    McResult,
    SmallGain,
    controllability,
    lyapunov_mc,
    marginal_stability,
    sdp_mc,
    small_gain,
)

__version__ = "0.1.0"

__all__ = [
    "block_to_per_axis",
    "CascadeResult",
    "Certificate",
    "CertificateError",
    "certify",
    "Check",
    "Controllability",
    "controllability",
    "controller_certificate",
    "CONTROLLERS",
    "cube",
    "DimensionError",
    "dodecahedron",
    "ExpressionError",
    "FlatReference",
    "hgamma_condition",
    "hgamma_grid",
    "HGammaCondition",
    "HGammaGrid",
    "icosahedron",
    "InfeasibleReferenceError",
    "initial_error_at_rest",
    "input_set_bounds",
    "InputSetBounds",
    "InscribedCube",
    "InvalidParameterError",
    "lemma2_bounds",
    "lemma3_bounds",
    "load_scenario",
    "lyapunov_mc",
    "marginal_stability",
    "MarginalStability",
    "maximize_inscribed_cube",
    "McResult",
    "MpcCertError",
    "MpcCertWarning",
    "MPCStep",
    "NonFiniteError",
    "NotMarginallyStableError",
    "octahedron",
    "OuterLoopModel",
    "paper_scenario",
    "per_axis_to_block",
    "Polytope",
    "polytope_by_name",
    "QuadrotorParameters",
    "rho_star",
    "RhoEnclosure",
    "RhoStar",
    "RigorousProof",
    "Scenario",
    "ScenarioError",
    "sdp_mc",
    "simulate_cascade",
    "simulate_outer_loop",
    "SimulationResult",
    "small_gain",
    "SmallGain",
    "SolverError",
    "load_sweep",
    "PlantDisturbance",
    "sweep",
    "SweepResult",
    "sphere_polytope",
    "ThrustMargin",
    "to_block",
    "Tolerances",
    "TrackingMPC",
    "UncontrollableError",
    "write_report",
    "__version__",
]
