"""Linearization and linear-quadratic regulator design (python-control names).

:func:`lqr` is written in JAX and is differentiable with respect to A, B, Q and R: the
Riccati solution from the matrix-sign method is refined by one Newton-Kleinman step,
whose derivative at the fixed point equals the implicit-function derivative.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.arguments import real_array, require
from furuta_jax._internal.pytree import is_concrete
from furuta_jax.model import paper
from furuta_jax.model.dynamics import dynamics
from furuta_jax.model.params import FurutaParams

__all__ = ["linearize", "lqr", "lyap", "sliding_poles", "care_residual", "paper_lqr_gain", "sliding_surface", "SLIDING_SURFACES",
           "StaticOffset", "static_offset"]

UPRIGHT = np.zeros(4)  # NumPy: importing the package must not start a JAX backend


def linearize(params: FurutaParams, z0: jnp.ndarray | None = None, u0: float = 0.0):
    """Jacobians (A, B) of :func:`dynamics` at (z0, u0), upright equilibrium by default.

    Returns:
        A: (4, 4) state matrix (1/s, 1/s^2 entries). B: (4,) input vector (1/(kg m^2)).
    """
    require("params", params, FurutaParams, "a FurutaParams")
    if z0 is not None:
        real_array("z0", z0, shape=(4,))
    real_array("u0", u0, shape=())
    return _linearize(params, z0, u0)


@jax.jit  # one compiled program per process; op by op it would compile some 50 small ones
def _linearize(params: FurutaParams, z0: jnp.ndarray | None = None, u0: float = 0.0):
    z0 = jnp.asarray(UPRIGHT if z0 is None else z0)
    A = jax.jacfwd(dynamics, argnums=1)(params, z0, u0)
    B = jax.jacfwd(dynamics, argnums=2)(params, z0, jnp.asarray(u0, z0.dtype))
    return A, B


def _square(name: str, M) -> int:
    M = real_array(name, M)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ValueError(f"{name} must be a square matrix (n, n); got shape {tuple(M.shape)}")
    return M.shape[0]


def lyap(A: jnp.ndarray, Q: jnp.ndarray) -> jnp.ndarray:
    """X solving A^T X + X A + Q = 0 (A Hurwitz), by a Kronecker-product solve."""
    n = _square("A", A)
    real_array("Q", Q, shape=(n, n))
    A = jnp.asarray(A)
    eye = jnp.eye(n, dtype=A.dtype)
    # Row-major vec: vec(A^T X) = (A^T kron I) vec(X), vec(X A) = (I kron A^T) vec(X).
    lhs = jnp.kron(A.T, eye) + jnp.kron(eye, A.T)
    X = jnp.linalg.solve(lhs, -jnp.reshape(Q, -1)).reshape(n, n)
    return (X + X.T) / 2.0


def _as_2d(B: jnp.ndarray, R) -> tuple[jnp.ndarray, jnp.ndarray]:
    B = jnp.asarray(B)
    B = B.reshape(-1, 1) if B.ndim == 1 else B
    R = jnp.atleast_2d(jnp.asarray(R, dtype=B.dtype))
    return B, R


def _care_sign(A, G, Q, iterations: int = 60):
    # Roberts' matrix-sign method on the Hamiltonian; needs no stabilizing initial gain.
    n = A.shape[0]
    H = jnp.block([[A, -G], [-Q, -A.T]])

    def body(_, Z):
        c = jnp.abs(jnp.linalg.det(Z)) ** (-1.0 / (2 * n))
        Zs = c * Z
        return 0.5 * (Zs + jnp.linalg.inv(Zs))

    W = jax.lax.fori_loop(0, iterations, body, H)
    W11, W12, W21, W22 = W[:n, :n], W[:n, n:], W[n:, :n], W[n:, n:]
    eye = jnp.eye(n, dtype=A.dtype)
    lhs = jnp.concatenate([W12, W22 + eye], axis=0)
    rhs = -jnp.concatenate([W11 + eye, W21], axis=0)
    P = jnp.linalg.lstsq(lhs, rhs)[0]
    return (P + P.T) / 2.0


def lqr(A: jnp.ndarray, B: jnp.ndarray, Q: jnp.ndarray, R) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Continuous-time LQR: minimise the integral of z^T Q z + u^T R u for z' = A z + B u.

    Args:
        A: (n, n) state matrix. B: (n,) or (n, m) input matrix.
        Q: (n, n) symmetric positive semidefinite state weight. R: scalar or (m, m) input weight.

    Returns:
        K: gain of u = -K z, shape (n,) when B is a vector, else (m, n).
        P: (n, n) stabilizing solution of A^T P + P A - P B R^-1 B^T P + Q = 0.
    """
    _check_design(A, B, Q, R)
    vector_input = jnp.ndim(B) == 1
    A = jnp.asarray(A)
    Q = jnp.asarray(Q, dtype=A.dtype)
    B2, R2 = _as_2d(B, R)
    G = B2 @ jnp.linalg.solve(R2, B2.T)
    P0 = jax.lax.stop_gradient(_care_sign(A, G, Q))
    # One Newton-Kleinman step: polishes P0 and carries the exact derivative.
    K0 = jnp.linalg.solve(R2, B2.T @ P0)
    P = lyap(A - B2 @ K0, Q + K0.T @ R2 @ K0)
    K = jnp.linalg.solve(R2, B2.T @ P)
    return (K[0] if vector_input else K), P


def _check_design(A, B, Q, R) -> None:
    """``ValueError`` naming the argument unless (concrete) A, B, Q, R make an LQR problem with a
    stabilizing solution: A (n, n), B (n,) or (n, m), Q (n, n) symmetric >= 0, R (m, m) symmetric
    > 0 (a scalar for m = 1), all finite, and (A, B) stabilizable (every mode with Re >= 0
    reachable from u: rank [A - lambda I, B] = n, the Popov-Belevitch-Hautus test)."""
    n = _square("A", A)
    B = real_array("B", B)
    if B.ndim not in (1, 2) or B.shape[0] != n:
        raise ValueError(f"B must have shape ({n},) or ({n}, m); got {tuple(B.shape)}")
    m = 1 if B.ndim == 1 else B.shape[1]
    Q = real_array("Q", Q, shape=(n, n))
    R = real_array("R", R)
    if R.ndim > 2 or (R.ndim and R.shape != (m, m)) or (R.ndim == 0 and m != 1):
        raise ValueError(f"R must be a scalar (one input) or of shape ({m}, {m}); got shape {tuple(R.shape)}")
    if not is_concrete(A, B, Q, R):
        return
    A, B, Q, R = (np.asarray(v, dtype=float) for v in (A, B, Q, R))
    B, R = B.reshape(n, -1), R.reshape(m, m)
    for name, M in (("Q", Q), ("R", R)):
        if not np.allclose(M, M.T, rtol=1e-10, atol=1e-12 * max(1.0, np.max(np.abs(M)))):
            raise ValueError(f"{name} must be symmetric; got {np.array2string(M, precision=4, threshold=16)}")
    if np.min(np.linalg.eigvalsh(Q)) < -1e-10 * max(1.0, np.max(np.abs(Q))):
        raise ValueError(f"Q must be positive semidefinite (Q >= 0); its smallest eigenvalue is {np.min(np.linalg.eigvalsh(Q)):.3g}")
    if not np.min(np.linalg.eigvalsh(R)) > 0:
        raise ValueError(f"R must be positive definite (R > 0); got {np.array2string(R, precision=4, threshold=16)}")
    scale = max(1.0, np.linalg.norm(np.hstack([A, B]), 2))
    for lam in np.linalg.eigvals(A):
        if lam.real < -1e-9 * scale:
            continue  # a decaying mode needs no control
        pbh = np.hstack([A - lam * np.eye(n), B.astype(complex)])
        if np.linalg.svd(pbh, compute_uv=False)[-1] <= 1e-9 * scale:
            raise ValueError(f"(A, B) must be stabilizable: the mode {complex(lam):.4g} of A (Re >= 0) cannot be "
                             f"moved by the input B (rank [A - lambda I, B] < {n})")


def care_residual(A, B, Q, R, P) -> jnp.ndarray:
    """A^T P + P A - P B R^-1 B^T P + Q; zero at a Riccati solution."""
    n = _square("A", A)
    real_array("B", B)
    real_array("Q", Q, shape=(n, n))
    real_array("P", P, shape=(n, n))
    real_array("R", R)
    A, P, Q = jnp.asarray(A), jnp.asarray(P), jnp.asarray(Q)
    B2, R2 = _as_2d(B, R)
    return A.T @ P + P @ A - P @ B2 @ jnp.linalg.solve(R2, B2.T @ P) + Q


def sliding_poles(A: jnp.ndarray, B: jnp.ndarray, K: jnp.ndarray) -> jnp.ndarray:
    """Poles of the ideal sliding motion on sigma = K z = 0 (n - 1 of them).

    With the equivalent control u = -(K B)^-1 K A z the closed loop is
    (I - B K / (K B)) A, which has one zero eigenvalue (the direction off the surface)
    and the n - 1 sliding-mode poles returned here, sorted by real part.
    """
    n = _square("A", A)
    real_array("B", np.reshape(B, -1) if not isinstance(B, jax.core.Tracer) and np.size(B) == n else B, shape=(n,))
    real_array("K", np.reshape(K, -1) if not isinstance(K, jax.core.Tracer) and np.size(K) == n else K, shape=(n,))
    return _sliding_poles(A, B, K)


@jax.jit
def _sliding_poles(A: jnp.ndarray, B: jnp.ndarray, K: jnp.ndarray) -> jnp.ndarray:
    B = jnp.reshape(B, -1)
    K = jnp.reshape(K, -1)
    Aeq = (jnp.eye(A.shape[0]) - jnp.outer(B, K) / (K @ B)) @ A
    eig = jnp.linalg.eigvals(Aeq)
    eig = eig[jnp.argsort(jnp.abs(eig))][1:]
    return eig[jnp.argsort(eig.real)]


class StaticOffset(NamedTuple):
    """The rest state that holds a steady disturbance on the sliding surface (see :func:`static_offset`).

    Attributes:
        tilt: (2,) pendulum tilt phi2 per unit steady disturbance in the arm (d1) and the
            pendulum (d2) channel (rad per rad/s^2).
        surface_ratio: phi1 / phi2 on sigma = K z = 0 at rest, -(K3 / K1).
        arm: (2,) arm offset phi1 per unit d1 and d2 (rad per rad/s^2): surface_ratio * tilt.
    """

    tilt: np.ndarray
    surface_ratio: float
    arm: np.ndarray


def static_offset(params: FurutaParams, K) -> StaticOffset:
    """Where a steady disturbance leaves the plant at rest on the sliding surface.

    At rest (phi1' = phi2' = 0) the linearized plant (:func:`linearize`) with disturbances
    d1, d2 added to phi1'' and phi2'' (rad/s^2) needs 0 = A[1,2] phi2 + B[1] u + d1 and
    0 = A[3,2] phi2 + B[3] u + d2: the torque and the pendulum tilt phi2 that hold it are
    fixed by the plant alone. On sigma = K1 phi1 + K3 phi2 = 0 that tilt sets the arm at
    phi1 = -(K3 / K1) phi2, whatever the controller's gains. ``K``: (4,) sliding surface.
    """
    A, B = (np.asarray(m, dtype=float) for m in linearize(params))
    M = np.array([[A[1, 2], B[1]], [A[3, 2], B[3]]])
    tilt = np.linalg.solve(M, -np.eye(2))[0]  # phi2 per unit d1 (column 0) and d2 (column 1)
    K = np.asarray(K, dtype=float)
    ratio = float(-K[2] / K[0])
    return StaticOffset(tilt, ratio, ratio * tilt)


@functools.lru_cache(maxsize=2)
def _paper_lqr_gain(x64: bool) -> np.ndarray:  # keyed by precision: float32 gives a coarser K
    # NumPy (the stable invariant subspace of the Hamiltonian, refined by one Newton-Kleinman
    # step): a cold process would spend seconds compiling or running :func:`lqr` op by op.
    A, B, Q, R = (np.asarray(m, dtype=float) for m in (paper.A, np.reshape(paper.B, (-1, 1)), paper.Q, [[paper.R]]))
    G = B @ np.linalg.solve(R, B.T)
    w, v = np.linalg.eig(np.block([[A, -G], [-Q, -A.T]]))
    stable = v[:, w.real < 0]
    n = A.shape[0]
    P = np.real(stable[n:] @ np.linalg.inv(stable[:n]))
    P = (P + P.T) / 2
    K = np.linalg.solve(R, B.T @ P)
    Ac = A - B @ K  # Newton-Kleinman: Ac^T P + P Ac = -(Q + K^T R K)
    rhs = -(Q + K.T @ R @ K)
    P = np.linalg.solve(np.kron(np.eye(n), Ac.T) + np.kron(Ac.T, np.eye(n)), rhs.reshape(-1, order="F")).reshape(n, n, order="F")
    K = np.linalg.solve(R, B.T @ (P + P.T) / 2).reshape(-1)
    return K.astype(np.float32).astype(float) if not x64 else K


def paper_lqr_gain(A=None, B=None, Q=None, R=None) -> np.ndarray:
    """K_LQR (4,) of the paper's (32) with its printed Q, R, or of any of them replaced.

    The one route to K_LQR in the package: the default is computed once per process
    (it differs from the printed K, see docs/interpretation.md). Returns a NumPy array;
    use :func:`lqr` directly to differentiate through the Riccati solution.
    """
    if A is None and B is None and Q is None and R is None:
        return _paper_lqr_gain(bool(jax.config.jax_enable_x64)).copy()
    pick = lambda name, v, d: jnp.asarray(d if v is None else real_array(name, v))  # noqa: E731
    K, _ = lqr(pick("A", A, paper.A), pick("B", B, paper.B), pick("Q", Q, paper.Q), paper.R if R is None else R)
    return np.asarray(K)


SLIDING_SURFACES = ("printed", "lqr")


def sliding_surface(name: str) -> np.ndarray:
    """The NDO-SMC sliding surface K (4,) by name: ``"printed"`` (the paper's) or ``"lqr"``."""
    if name not in SLIDING_SURFACES:
        raise ValueError(f"K must be one of {list(SLIDING_SURFACES)} or 4 numbers; got {name!r}")
    return np.array(paper.K) if name == "printed" else paper_lqr_gain()
