"""The zero-order-hold discretization of a linear system, written once.

``x' = A x + B u`` with ``u`` held over ``[0, T]`` gives ``x(T) = Phi x(0) + Gamma u`` with
``exp([[A, B], [0, 0]] T) = [[Phi, Gamma], [0, I]]`` (Van Loan, 1978): one matrix exponential,
exact up to its rounding, for any A (singular or not). The linear plant steps with it, the
controller designs discretize their model with it (``fullcar.design``), and the verification
of the Kalman filter uses it for its offline truth.

scipy's ``signal.cont2discrete(..., method="zoh")`` computes the same block exponential; it is
not used because it also builds C and D and returns views of a larger array for each call.
"""
from __future__ import annotations

import numpy as np


def zoh_block(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """The block matrix ``[[A, B], [0, 0]]`` whose exponential holds Phi and Gamma."""
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    n, m = B.shape
    if A.shape != (n, n):
        raise ValueError(f"A is {A.shape}, B is {B.shape}: A must be square with as many rows as B")
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    return block


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Phi = e^{AT} and Gamma = integral over [0, T] of e^{At} dt B, by one block exponential.

    Parameters
    ----------
    A : (n, n) array_like
        State matrix.
    B : (n, m) array_like
        Input matrix.
    T : float
        Hold period [s].

    Returns
    -------
    Phi, Gamma : numpy.ndarray
        (n, n) and (n, m), contiguous arrays of their own.

    Examples
    --------
    >>> Phi, Gamma = zoh([[0.0]], [[1.0]], 0.5)  # an integrator: x(T) = x(0) + T u
    >>> float(Phi[0, 0]), float(Gamma[0, 0])
    (1.0, 0.5)
    """
    block = zoh_block(A, B)
    n = block.shape[0] - np.shape(B)[1]
    e = expm_function()(block * T)
    return e[:n, :n].copy(), e[:n, n:].copy()


def expm_function():
    """scipy's ``expm``, imported on first use and not with this module: the nonlinear plant steps
    without scipy, and a linear one calls this when it is built, so a missing scipy is named then."""
    from scipy.linalg import expm

    return expm
