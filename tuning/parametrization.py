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

With ``space="design"`` (:mod:`tuning.design`) the four entries of p1..p4 are the observer's
(log omega_n, log zeta) per channel and those of K1..K4 the sliding motion's poles and
log |K B|: every theta is a stable observer and a stable sliding surface. A block tuned in part
(``p1, p2`` without ``p3, p4``) has no poles of its own: its entries stay in the gains' coordinates.
"""

from __future__ import annotations

import dataclasses
from typing import Iterable, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.controllers import NdoSmc
from furuta_jax.model.linear import lqr
from furuta_jax.tuning.design import observer_design, observer_from_design, surface_design, surface_from_design

__all__ = [
    "SPACES", "GAINS", "GROUPS", "K_NAMES", "LQR_NAMES", "Parametrization", "expand_names", "gains_of", "to_unconstrained",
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
SPACES = ("gains", "design")
"""Coordinate systems of theta: the gains themselves (log, log-odds, signed log) or the design coordinates."""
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
    """Which gains theta holds and in which coordinates (static, hashable: a jit static argument).

    Attributes:
        names: tuned gain names in canonical order (see :data:`GAINS`).
        K_signs: sign of each K entry (+1 or -1), used when K1..K4 are tuned in the gains' coordinates.
        space: ``"gains"`` or ``"design"`` (:mod:`tuning.design`: observer and sliding poles).
        assignment: the observer's channel assignment (design coordinates of p).
        A, B: the nominal model as nested tuples (design coordinates of K). KB_sign: sign of K B.
    """

    names: tuple[str, ...]
    K_signs: tuple[float, float, float, float] = (-1.0, -1.0, -1.0, -1.0)
    space: str = "gains"
    assignment: str = "as_printed"
    A: tuple | None = None
    B: tuple | None = None
    KB_sign: float = 1.0

    @classmethod
    def create(cls, names: Iterable[str], K_start=None, *, space: str = "gains", assignment: str = "as_printed",
               A=None, B=None) -> "Parametrization":
        names = expand_names(names)
        if space not in SPACES:
            raise ValueError(f"space must be one of {list(SPACES)}; got {space!r}")
        signs = (-1.0,) * 4
        if K_start is not None:
            K_start = np.asarray(K_start, dtype=float)
            if space == "gains" and any(n in names for n in K_NAMES) and np.any(K_start == 0):
                raise ValueError(f"K must have no zero entry to tune it in log-magnitude; got {K_start.tolist()}")
            signs = tuple(float(s) for s in np.where(K_start < 0, -1.0, 1.0))
        extra = {}
        if space == "design":  # a block tuned in part keeps the gains' coordinates (:meth:`block`)
            if all(n in names for n in K_NAMES):
                if A is None or B is None or K_start is None:
                    raise ValueError("space 'design' with K needs the nominal A, B and the starting K")
                A, B = np.asarray(A, float), np.asarray(B, float)
                extra = dict(A=tuple(map(tuple, A.tolist())), B=tuple(B.tolist()), KB_sign=float(np.sign(K_start @ B)))
        return cls(names=names, K_signs=signs, space=space, assignment=assignment, **extra)

    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def lqr(self) -> bool:
        return any(n in LQR_NAMES for n in self.names)

    def block(self, group: tuple[str, ...]) -> int | None:
        """Index in theta of the first of ``group`` when the design coordinates hold the group, else ``None``."""
        if self.space != "design" or not all(n in self.names for n in group):
            return None
        return self.names.index(group[0])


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
    missing = [n for n in param.names if n not in values]
    if missing:
        raise ValueError(f"no starting value for gain {missing[0]!r}")
    blocks = {}
    i_p, i_K = param.block(GROUPS["p"]), param.block(K_NAMES)
    if i_p is not None:
        blocks.update(zip(GROUPS["p"], observer_design([values[n] for n in GROUPS["p"]], param.assignment)))
    if i_K is not None:
        t, sign = surface_design([values[n] for n in K_NAMES], param.A, param.B)
        if sign != param.KB_sign:
            raise ValueError(f"K B must keep the sign of the starting K ({param.KB_sign:+g})")
        blocks.update(zip(K_NAMES, t))
    theta = []
    for name in param.names:
        if name in blocks:
            theta.append(float(blocks[name]))
            continue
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
    i_p, i_K = param.block(GROUPS["p"]), param.block(K_NAMES)
    if i_p is not None:
        out.update(zip(GROUPS["p"], observer_from_design(theta[i_p:i_p + 4], param.assignment)))
    if i_K is not None:
        out.update(zip(K_NAMES, surface_from_design(theta[i_K:i_K + 4], np.array(param.A), np.array(param.B), param.KB_sign)))
    for i, name in enumerate(param.names):
        t = theta[i]
        if name in out:
            continue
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
