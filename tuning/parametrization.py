"""Unconstrained coordinates of the tunable gains, and the controller they build.

The optimiser works on a flat vector theta (float64, shape (n,)) of unconstrained
numbers, one per tuned gain, in the order of :attr:`Parametrization.names`:

- positive gains (p1..p4, c1, c2, Omega and the LQR weights q1..q4, r) in log space,
  gain = exp(theta);
- the power-rate exponent gamma through a logistic squashing map into (0, 1),
  gamma = 1 / (1 + exp(-theta));
- the sliding-surface entries K1..K4 as sign * exp(theta) with the sign of the starting
  value: K keeps its sign pattern (the paper's K is all negative) and no entry can
  cross zero, which would put the surface through an unstable configuration
  (K B = 0 makes the law undefined).

Gains that are not tuned are taken from a base :class:`~furuta_jax.NdoSmc`. Tuning
the LQR weights (``q1..q4``, ``r``: Q = diag(q), R = r) replaces K by the gain of the
differentiable :func:`furuta_jax.lqr` on the controller's nominal (A, B); only the ratios
Q / R matter (K(aQ, aR) = K(Q, R)), so one direction of (q, r) is flat.
"""

from __future__ import annotations

import dataclasses
from typing import Iterable, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.controllers import NdoSmc
from furuta_jax.model.linear import lqr

__all__ = [
    "GAINS", "GROUPS", "K_NAMES", "LQR_NAMES", "Parametrization", "expand_names", "gains_of", "to_unconstrained",
    "from_unconstrained", "build_controller",
]

K_NAMES = ("K1", "K2", "K3", "K4")
LQR_NAMES = ("q1", "q2", "q3", "q4", "r")
GAINS = ("p1", "p2", "p3", "p4", "c1", "c2", "gamma") + K_NAMES + ("Omega",) + LQR_NAMES
"""Every name that can be tuned, in canonical order."""
GROUPS = {
    "p": ("p1", "p2", "p3", "p4"),
    "switching": ("c1", "c2", "gamma"),
    "ndo_smc": ("p1", "p2", "p3", "p4", "c1", "c2", "gamma"),
    "K": K_NAMES,
    "lqr": LQR_NAMES,
}
"""Shorthands accepted wherever a list of gain names is."""
_POSITIVE = frozenset(("p1", "p2", "p3", "p4", "c1", "c2", "Omega") + LQR_NAMES)


def expand_names(names: Iterable[str]) -> tuple[str, ...]:
    """Canonically ordered, duplicate-free gain names from names and group shorthands.

    Raises ``ValueError`` for an unknown name, or for K entries together with LQR weights
    (K is either tuned directly or derived from the weights).
    """
    if isinstance(names, str):
        names = [n for n in names.split(",") if n.strip()]
    chosen: set[str] = set()
    for raw in names:
        name = str(raw).strip()
        if name in GROUPS:
            chosen.update(GROUPS[name])
        elif name in GAINS:
            chosen.add(name)
        else:
            raise ValueError(f"unknown gain name {name!r}; allowed: {list(GAINS)} or groups {list(GROUPS)}")
    if not chosen:
        raise ValueError("no gain to tune: name at least one of " + ", ".join(GAINS))
    if chosen & set(K_NAMES) and chosen & set(LQR_NAMES):
        raise ValueError("tune either K entries (K1..K4) or the LQR weights (q1..q4, r), not both")
    return tuple(n for n in GAINS if n in chosen)


@dataclasses.dataclass(frozen=True)
class Parametrization:
    """Which gains theta holds (static, hashable: a jit static argument).

    Attributes:
        names: tuned gain names in canonical order (see :data:`GAINS`).
        K_signs: sign of each K entry (+1 or -1), used when K1..K4 are tuned.
    """

    names: tuple[str, ...]
    K_signs: tuple[float, float, float, float] = (-1.0, -1.0, -1.0, -1.0)

    @classmethod
    def create(cls, names: Iterable[str], K_start=None) -> "Parametrization":
        names = expand_names(names)
        signs = (-1.0,) * 4
        if K_start is not None:
            K_start = np.asarray(K_start, dtype=float)
            if any(n in names for n in K_NAMES) and np.any(K_start == 0):
                raise ValueError(f"K must have no zero entry to tune it in log-magnitude; got {K_start.tolist()}")
            signs = tuple(float(s) for s in np.where(K_start < 0, -1.0, 1.0))
        return cls(names=names, K_signs=signs)

    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def lqr(self) -> bool:
        return any(n in LQR_NAMES for n in self.names)


def gains_of(controller: NdoSmc, Q=None, R=None) -> dict[str, float]:
    """The tunable values of a controller as plain floats (q, r from Q, R when given)."""
    out = {f"p{i + 1}": float(controller.p[i]) for i in range(4)}
    out.update(c1=float(controller.c1), c2=float(controller.c2), gamma=float(controller.gamma), Omega=float(controller.Omega))
    out.update({f"K{i + 1}": float(controller.K[i]) for i in range(4)})
    if Q is not None:
        Qd = np.diag(np.asarray(Q, dtype=float))
        out.update({f"q{i + 1}": float(Qd[i]) for i in range(4)})
        out["r"] = float(np.asarray(R, dtype=float).reshape(()))
    return out


def to_unconstrained(values: Mapping[str, float], param: Parametrization) -> jnp.ndarray:
    """theta (n,) from gain values; raises ``ValueError`` for a value outside its range."""
    theta = []
    for name in param.names:
        if name not in values:
            raise ValueError(f"no starting value for gain {name!r}")
        v = float(values[name])
        if not np.isfinite(v):
            raise ValueError(f"{name} must be finite; got {v}")
        if name in _POSITIVE:
            if v <= 0:
                raise ValueError(f"{name} must be > 0 to tune it in log space; got {v:g}")
            theta.append(np.log(v))
        elif name == "gamma":
            if not 0 < v < 1:
                raise ValueError(f"gamma must be in the open interval (0, 1); got {v:g}")
            theta.append(np.log(v) - np.log1p(-v))
        else:  # K entries
            s = param.K_signs[K_NAMES.index(name)]
            if v == 0 or np.sign(v) != s:
                raise ValueError(f"{name} must be nonzero with the sign of the starting K ({s:+g}); got {v:g}")
            theta.append(np.log(abs(v)))
    return jnp.asarray(np.array(theta, dtype=float))


def from_unconstrained(theta: jnp.ndarray, param: Parametrization) -> dict[str, jnp.ndarray]:
    """Gain values (traceable) from theta; the inverse of :func:`to_unconstrained`."""
    out = {}
    for i, name in enumerate(param.names):
        t = theta[i]
        if name in _POSITIVE:
            out[name] = jnp.exp(t)
        elif name == "gamma":
            out[name] = jax.nn.sigmoid(t)
        else:
            out[name] = param.K_signs[K_NAMES.index(name)] * jnp.exp(t)
    return out


def build_controller(theta: jnp.ndarray, param: Parametrization, base: NdoSmc, Q=None, R=None) -> NdoSmc:
    """The NDO-SMC with the gains in theta and everything else from ``base`` (traceable).

    Args:
        theta: unconstrained gains (n,).
        param: what theta holds.
        base: controller supplying the untuned gains, the model (A, B) and the modes.
        Q: starting LQR state weight (4, 4), needed when ``param`` tunes some but not all
            of q1..q4, r.
        R: starting LQR input weight (scalar), needed in the same case.
    """
    g = from_unconstrained(theta, param)
    p = jnp.stack([g.get(f"p{i + 1}", base.p[i]) for i in range(4)])
    changes = dict(p=p, c1=g.get("c1", base.c1), c2=g.get("c2", base.c2), gamma=g.get("gamma", base.gamma),
                   Omega=g.get("Omega", base.Omega))
    if any(n in K_NAMES for n in param.names):
        changes["K"] = jnp.stack([g.get(f"K{i + 1}", base.K[i]) for i in range(4)])
    elif param.lqr:
        if Q is None or R is None:
            raise ValueError("tuning LQR weights needs the starting Q and R")
        Qd = jnp.diag(jnp.asarray(Q))
        q = jnp.stack([g.get(f"q{i + 1}", Qd[i]) for i in range(4)])
        r = g.get("r", jnp.asarray(R).reshape(()))
        K, _ = lqr(base.A, base.B, jnp.diag(q), r)
        changes["K"] = K
    return dataclasses.replace(base, **changes)
