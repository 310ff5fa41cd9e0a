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
from .margin import HGammaCondition, HGammaGrid, ThrustMargin, hgamma_condition, hgamma_grid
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
from .reference import FlatReference
from .scenario import Scenario, load_scenario, paper_scenario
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
    "Certificate",
    "CertificateError",
    "Check",
    "Controllability",
    "DimensionError",
    "ExpressionError",
    "FlatReference",
    "HGammaCondition",
    "HGammaGrid",
    "InfeasibleReferenceError",
    "InputSetBounds",
    "InscribedCube",
    "InvalidParameterError",
    "MarginalStability",
    "McResult",
    "MpcCertError",
    "MpcCertWarning",
    "NonFiniteError",
    "NotMarginallyStableError",
    "OuterLoopModel",
    "Polytope",
    "RhoStar",
    "Scenario",
    "ScenarioError",
    "SmallGain",
    "SolverError",
    "ThrustMargin",
    "Tolerances",
    "UncontrollableError",
    "block_to_per_axis",
    "certify",
    "controllability",
    "cube",
    "dodecahedron",
    "hgamma_condition",
    "hgamma_grid",
    "icosahedron",
    "input_set_bounds",
    "lemma2_bounds",
    "lemma3_bounds",
    "load_scenario",
    "lyapunov_mc",
    "maximize_inscribed_cube",
    "marginal_stability",
    "octahedron",
    "paper_scenario",
    "per_axis_to_block",
    "polytope_by_name",
    "rho_star",
    "sdp_mc",
    "small_gain",
    "sphere_polytope",
    "to_block",
    "__version__",
]
