"""The vehicle model and its polynomials over a stack of parameter sets.

python-control builds, discretises and converts one system at a time; a
Monte Carlo campaign or a margin study needs the same for thousands of sampled
vehicles. These functions do it with numpy over a leading stack axis and are
checked against the python-control path in the tests:

- :func:`vehicle_matrices` builds the ``A``, ``B`` of
  :func:`depth_design.model.vehicle.vehicle_ss` for each row of parameters;
- :func:`discretize_stack` applies what :func:`control.c2d` applies through
  :func:`scipy.signal.cont2discrete` (Euler: ``I + ts·A``, ``ts·B``; ZOH: the
  exponential of the block matrix ``ts·[[A, B], [0, 0]]``, with
  :func:`scipy.linalg.expm` over the stack);
- :func:`delta_stack` gives the discrete models in delta form (``δ = (z − 1)/ts``);
- :func:`ss2tf_stack` is ``control.ss2tf`` by the Faddeev–LeVerrier recursion;
- :func:`roots_stack` is ``numpy.roots`` (companion-matrix eigenvalues) on a stack.

Polynomials are coefficient arrays, highest power first, one row per system.

Examples
--------
>>> import numpy as np
>>> from depth_design.model.vehicle import Vehicle
>>> p = vehicle_params(Vehicle())[None, :]
>>> A, B = vehicle_matrices(p)
>>> A.shape, B.shape
((1, 4, 4), (1, 4, 2))
>>> num, den = ss2tf_stack(A, B[:, :, :1], np.array([1.0, 0.0, 0.0, 0.0]))
>>> num.round(9).tolist(), den.round(9).tolist()
([[0.0, 0.0, 0.0, 0.0, 50.0]], [[1.0, 2.8, 2.8, 2.4, 0.0]])
"""

from __future__ import annotations

import numpy as np

from ..core.errors import ConfigError
from .vehicle import Vehicle

__all__ = [
    "VEHICLE_FIELDS",
    "delta_stack",
    "discretize_stack",
    "polymul_stack",
    "polyval_stack",
    "roots_stack",
    "ss2tf_stack",
    "vehicle_matrices",
    "vehicle_params",
]

#: Order of the vehicle parameters in a parameter row.
VEHICLE_FIELDS = ("u0", "a1", "a2", "b1", "tau_act")


def vehicle_params(vehicle: Vehicle, *, a2: float | None = None) -> np.ndarray:
    """The row ``[u0, a1, a2, b1, tau_act]`` of a vehicle (``a2`` overridable)."""
    row = np.array([getattr(vehicle, f) for f in VEHICLE_FIELDS], dtype=float)
    if a2 is not None:
        row[2] = a2
    return row


def vehicle_matrices(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``A`` (N, 4, 4) and ``B`` (N, 4, 2) of eq. (4) with ``+b1``, per row.

    The same entries as :func:`depth_design.model.vehicle.vehicle_ss`; the columns of
    ``B`` are the inputs ``delta_cmd`` and ``w_z``.

    Parameters
    ----------
    params : ndarray, shape (N, 5)
        Rows ``[u0, a1, a2, b1, tau_act]``.
    """
    p = np.atleast_2d(np.asarray(params, dtype=float))
    if p.ndim != 2 or p.shape[1] != len(VEHICLE_FIELDS):
        raise ConfigError(f"vehicle parameters must have shape (N, 5); got shape {p.shape}")
    u0, a1, a2, b1, tau = p.T
    n = p.shape[0]
    A = np.zeros((n, 4, 4))
    A[:, 0, 1] = u0
    A[:, 1, 2] = 1.0
    A[:, 2, 1] = -a2
    A[:, 2, 2] = -a1
    A[:, 2, 3] = b1
    A[:, 3, 3] = -1.0 / tau
    B = np.zeros((n, 4, 2))
    B[:, 3, 0] = 1.0 / tau
    B[:, 0, 1] = 1.0
    return A, B


def discretize_stack(
    A: np.ndarray, B: np.ndarray, ts: float, method: str
) -> tuple[np.ndarray, np.ndarray]:
    """Discretise a stack of continuous ``(A, B)`` as :func:`control.c2d` does.

    Parameters
    ----------
    A : ndarray, shape (N, n, n)
    B : ndarray, shape (N, n, m)
    ts : float
        Sampling time [s].
    method : {"euler", "zoh"}
        Forward Euler (``scipy.signal.cont2discrete``'s ``gbt`` with ``alpha = 0``,
        which is exactly ``I + ts·A``, ``ts·B``) or zero-order hold.

    Returns
    -------
    Ad, Bd : ndarray
    """
    n = A.shape[-1]
    if method == "euler":
        return np.eye(n) + ts * A, ts * B
    if method == "zoh":
        import scipy.linalg

        m = B.shape[-1]
        block = np.zeros((*A.shape[:-2], n + m, n + m))
        block[..., :n, :n] = A
        block[..., :n, n:] = B
        phi = scipy.linalg.expm(ts * block)
        return phi[..., :n, :n], phi[..., :n, n:]
    raise ConfigError(f"discretization must be one of 'euler', 'zoh'; got {method!r}")


def delta_stack(
    A: np.ndarray, B: np.ndarray, ts: float, method: str
) -> tuple[np.ndarray, np.ndarray]:
    """The discretised stack in delta form: ``A_δ = (A_d − I)/ts``, ``B_δ = B_d/ts``.

    With ``δ = (z − 1)/ts``, ``C (zI − A_d)⁻¹ B_d = C (δI − A_δ)⁻¹ B_δ``: the
    discrete transfer function as a rational function of ``δ``, whose
    coefficients stay well conditioned when the poles crowd near ``z = 1``
    (small ``ts``), where polynomials in ``z`` lose digits. Euler gives
    ``A_δ = A``, ``B_δ = B`` exactly; ZOH gives ``A_δ = A Γ/ts``, ``B_δ = Γ B/ts``
    with ``Γ = ∫₀^ts e^{As} ds`` from the exponential of ``ts·[[A, I], [0, 0]]``
    (``e^{A ts} − I = A Γ``, so no difference of nearly equal numbers is formed).

    Examples
    --------
    >>> import numpy as np
    >>> from depth_design.model.vehicle import Vehicle
    >>> A, B = vehicle_matrices(vehicle_params(Vehicle())[None, :])
    >>> Ad, Bd = discretize_stack(A, B, 0.1, "zoh")
    >>> Adl, Bdl = delta_stack(A, B, 0.1, "zoh")
    >>> bool(np.allclose(np.eye(4) + 0.1 * Adl, Ad, rtol=0, atol=1e-14))
    True
    """
    if method == "euler":
        return A.copy(), B.copy()
    if method == "zoh":
        import scipy.linalg

        n = A.shape[-1]
        block = np.zeros((*A.shape[:-2], 2 * n, 2 * n))
        block[..., :n, :n] = A
        block[..., :n, n:] = np.eye(n)
        gamma = scipy.linalg.expm(ts * block)[..., :n, n:]
        return A @ gamma / ts, gamma @ B / ts
    raise ConfigError(f"discretization must be one of 'euler', 'zoh'; got {method!r}")


def ss2tf_stack(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of ``C (sI − A)⁻¹ B`` for each system of a stack.

    The Faddeev–LeVerrier recursion ``M₁ = I``, ``c_k = −tr(A M_k)/k``,
    ``M_{k+1} = A M_k + c_k I`` gives the characteristic polynomial
    ``sⁿ + c₁ sⁿ⁻¹ + … + c_n`` and ``adj(sI − A) = Σ M_k sⁿ⁻ᵏ``, so the
    numerator is ``Σ (C M_k B) sⁿ⁻ᵏ`` with no cancellation of leading terms
    (``control.ss2tf`` does one system at a time).

    Parameters
    ----------
    A : ndarray, shape (N, n, n)
    B : ndarray, shape (N, n, 1)
    C : ndarray, shape (n,) or (N, n)

    Returns
    -------
    num, den : ndarray, shape (N, n + 1)
        Highest power first; ``num[:, 0]`` is zero (strictly proper).
    """
    N, n = A.shape[0], A.shape[-1]
    Cs = np.broadcast_to(np.asarray(C, dtype=float), (N, n))
    b = B[:, :, 0]
    den = np.zeros((N, n + 1))
    num = np.zeros((N, n + 1))
    den[:, 0] = 1.0
    M = np.broadcast_to(np.eye(n), (N, n, n)).copy()
    for k in range(1, n + 1):
        num[:, k] = np.einsum("bi,bij,bj->b", Cs, M, b)
        AM = A @ M
        c = -np.trace(AM, axis1=1, axis2=2) / k
        den[:, k] = c
        M = AM + c[:, None, None] * np.eye(n)
    return num, den


def polymul_stack(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise product of two stacks of polynomials (``numpy.polymul`` per row)."""
    a = np.atleast_2d(a)
    b = np.atleast_2d(b)
    N = max(a.shape[0], b.shape[0])
    out = np.zeros((N, a.shape[1] + b.shape[1] - 1))
    for i in range(a.shape[1]):
        out[:, i : i + b.shape[1]] += a[:, i : i + 1] * b
    return out


def polyval_stack(coeffs: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Evaluate row ``i`` of ``coeffs`` at ``x[i, ...]`` (Horner), x real or complex.

    Parameters
    ----------
    coeffs : ndarray, shape (N, m)
    x : ndarray, shape (N,) or (N, W)

    Examples
    --------
    >>> import numpy as np
    >>> polyval_stack(np.array([[1.0, 0.0, -1.0], [0.0, 2.0, 1.0]]), np.array([3.0, 2.0])).tolist()
    [8.0, 5.0]
    """
    x = np.asarray(x)
    shape = (coeffs.shape[0],) + (1,) * (x.ndim - 1)
    out = np.empty(x.shape, dtype=np.result_type(coeffs, x))
    out[...] = coeffs[:, 0].reshape(shape)
    for j in range(1, coeffs.shape[1]):
        np.multiply(out, x, out=out)
        np.add(out, coeffs[:, j].reshape(shape), out=out)
    return out


def roots_stack(coeffs: np.ndarray) -> np.ndarray:
    """Roots of each row's polynomial: eigenvalues of its companion matrix.

    The leading coefficient of every row must be non-zero (the closed-loop
    polynomials here always have it); rows are normalised by it.

    Examples
    --------
    >>> import numpy as np
    >>> r = roots_stack(np.array([[1.0, -3.0, 2.0], [2.0, 0.0, -8.0]]))
    >>> np.sort(r.real, axis=1).tolist()
    [[1.0, 2.0], [-2.0, 2.0]]
    """
    c = np.asarray(coeffs, dtype=float)
    lead = c[:, :1]
    if np.any(lead == 0):
        raise ConfigError("roots_stack needs non-zero leading coefficients; got a zero one")
    m = c.shape[1] - 1
    comp = np.zeros((c.shape[0], m, m))
    comp[:, 0, :] = -c[:, 1:] / lead
    comp[:, np.arange(1, m), np.arange(m - 1)] = 1.0
    return np.linalg.eigvals(comp)
