"""Every exception mpccert raises (and no warnings).

Every exception derives from :class:`MpcCertError`, and also from the
built-in exception a caller would naturally catch (``ValueError`` for bad
input, ``RuntimeError`` for a numerical back end that failed), so both
``except MpcCertError`` and ``except ValueError`` work.

A hypothesis of a theorem that does not hold for a design is *not* an
exception: it is a failing :class:`~mpccert.certificate.Check` in the
certificate.  Exceptions are for input that cannot be used at all, and for
situations where nothing downstream can be computed.

mpccert issues no warnings (docs/design.md, "Conventions"): numerical
trouble that does not invalidate a result is recorded in the result — the
SDP solver's ``optimal_inaccurate`` in ``McResult.status``, shown in
``Certificate.to_text`` and judged by the checks of eq. (3); a solve that
was not optimal in ``MPCStep`` and counted by the closed-loop checks.  (An
``MpcCertWarning`` class was exported earlier but never raised; it was
removed, paper note 63.)
"""

from __future__ import annotations

__all__ = [
    "MpcCertError",
    "DimensionError",
    "NonFiniteError",
    "InvalidParameterError",
    "ExpressionError",
    "ScenarioError",
    "InfeasibleReferenceError",
    "NotMarginallyStableError",
    "UncontrollableError",
    "SolverError",
    "CertificateError",
    "CascadeError",
    "SingularAttitudeError",
    "SweepError",
    "SweepEngineError",
]


class MpcCertError(Exception):
    """Base class of every error raised by mpccert."""


class DimensionError(MpcCertError, ValueError):
    """An array has the wrong shape."""


class NonFiniteError(MpcCertError, ValueError):
    """An array or scalar contains NaN or infinity."""


class InvalidParameterError(MpcCertError, ValueError):
    """A parameter is outside its admissible range (e.g. ``h <= 0``)."""


class ExpressionError(MpcCertError, ValueError):
    """A reference expression cannot be parsed or evaluated."""


class ScenarioError(MpcCertError, ValueError):
    """A scenario file is malformed (unknown key, wrong type, missing key)."""


class InfeasibleReferenceError(MpcCertError, ValueError):
    """The reference leaves the thrust band, so that rho(t) <= 0 somewhere."""


class NotMarginallyStableError(MpcCertError, ValueError):
    """A computation needs a marginally stable system and did not get one."""


class UncontrollableError(MpcCertError, ValueError):
    """A computation needs a controllable pair (A, B) and did not get one."""


class SolverError(MpcCertError, RuntimeError):
    """A numerical back end (an SDP, a Lyapunov solve) failed."""


class CertificateError(MpcCertError, AssertionError):
    """``Certificate.verify(strict=True)`` found a check that does not hold."""


class CascadeError(MpcCertError, RuntimeError):
    """The cascade cannot continue: the desired thrust vanished or the heading became singular."""


class SingularAttitudeError(CascadeError, ExpressionError, InvalidParameterError):
    r"""The attitude built from a thrust direction and a heading is undefined.

    Raised by the one heading construction (:func:`mpccert.so3.heading_attitude`,
    :func:`mpccert.so3.heading_attitude_jet`) when the thrust vector vanishes
    or is horizontal along :math:`y_c = [-\sin\psi, \cos\psi, 0]`.  The same
    singularity is met by the reference (an :class:`ExpressionError` there:
    its expressions lead to it), by the cascade (a :class:`CascadeError`:
    the desired thrust leads to it) and by a direct call with bad vectors (an
    :class:`InvalidParameterError`); it is one type that each of those
    ``except`` clauses catches.
    """


class SweepError(ScenarioError):
    """A sweep file or sweep argument is invalid (the CLI exits with status 2)."""


class SweepEngineError(MpcCertError, RuntimeError):
    """The sweep engine failed (a task kept failing on the cluster); finished points are stored (exit status 3)."""
