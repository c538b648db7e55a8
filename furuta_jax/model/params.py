"""Physical parameters of the rotational (Furuta) pendulum.

The paper prints only the linearization (32); :meth:`FurutaParams.from_linearization`
inverts it under a replaceable closure (docs/interpretation.md, "Physical parameters").
"""

from __future__ import annotations

from typing import Mapping

import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import as_float, check, pytree_dataclass, set_fields

__all__ = ["FurutaParams", "PAPER_VARIATION", "FIELDS"]


FIELDS = ("m2", "l1", "l2", "J1", "J2", "g")
"""Names of the physical fields of :class:`FurutaParams` (kg, m, m, kg m^2, kg m^2, m/s^2), in order."""

PAPER_VARIATION: Mapping[str, float] = {"m2": 1.5, "l1": 1.1, "l2": 1.1, "J1": 1.05, "J2": 1.05}
"""Scale factors of Section 6: +50 % m2, +10 % l1, +10 % l2, +5 % J1, +5 % J2."""


@pytree_dataclass
class FurutaParams:
    """Physical parameters; every field is a JAX leaf (scalar or batched array).

    Attributes:
        m2: pendulum mass (kg).
        l1: arm length, pivot to pendulum joint (m).
        l2: distance from the pendulum joint to the pendulum's centre of gravity (m).
        J1: arm inertia about its rotation axis (kg m^2).
        J2: pendulum inertia about its centre of gravity (kg m^2).
        g: gravitational acceleration (m/s^2).
    """

    m2: jnp.ndarray
    l1: jnp.ndarray
    l2: jnp.ndarray
    J1: jnp.ndarray
    J2: jnp.ndarray
    g: jnp.ndarray = 9.81

    def __check_init__(self) -> None:
        set_fields(self, **{n: as_float(f"FurutaParams.{n}", getattr(self, n)) for n in FIELDS})
        self.validate()

    def validate(self) -> "FurutaParams":
        """Raise ``ValueError`` naming the first field that is not finite and > 0 (traced fields are skipped)."""
        for name in FIELDS:
            check(f"FurutaParams.{name}", getattr(self, name), lambda v: np.isfinite(v) & (v > 0), "finite and > 0 (SI units)")
        return self

    @classmethod
    def from_linearization(
        cls,
        A: np.ndarray,
        B: np.ndarray,
        *,
        g: float = 9.81,
        J2_ratio: float = 1.0 / 3.0,
    ) -> "FurutaParams":
        """Invert the upright linearization (A, B) into physical parameters.

        With a = J1 + m2 l1^2, b = m2 l1 l2, c = J2 + m2 l2^2, e = m2 g l2 and
        det = a c - b^2 the linearization is A[1,2] = -b e/det, A[3,2] = a e/det,
        B[1] = c/det, B[3] = -b/det: four equations for five unknowns. The closure
        J2 = J2_ratio * m2 l2^2 closes the set (1/3: a uniform rod pivoted at its end,
        the default).

        Args:
            A: (4, 4) state matrix at the upright equilibrium, state [phi1, phi1dot, phi2, phi2dot].
            B: (4,) or (4, 1) input matrix (arm torque, N m).
            g: gravitational acceleration (m/s^2).
            J2_ratio: closure J2 / (m2 l2^2), > 0.
        """
        A = np.asarray(A, dtype=float)
        B = np.asarray(B, dtype=float).reshape(4)
        check("J2_ratio", J2_ratio, J2_ratio > 0, "> 0")
        check("A", A, A.shape == (4, 4), "of shape (4, 4)")
        e = A[1, 2] / B[3]
        det = 1.0 / (A[3, 2] * B[1] / e - B[3] ** 2)
        a, b, c = A[3, 2] * det / e, -B[3] * det, B[1] * det
        check("A, B", (a, b, c, e, det), min(a, b, c, e, det) > 0, "a linearization of a Furuta pendulum (a, b, c, e, det > 0)")
        m2l2 = e / g
        l1 = b / m2l2
        l2 = c / ((1.0 + J2_ratio) * m2l2)
        m2 = m2l2 / l2
        return cls(m2=m2, l1=l1, l2=l2, J1=a - m2 * l1**2, J2=J2_ratio * m2 * l2**2, g=g)

    @classmethod
    def paper(cls, *, J2_ratio: float = 1.0 / 3.0) -> "FurutaParams":
        """The nominal set identified from the paper's (32), uniform-rod closure by default."""
        from furuta_jax.model import paper

        return cls.from_linearization(paper.A, paper.B, J2_ratio=J2_ratio)

    def scaled(self, factors: Mapping[str, float] | None = None, /, **kwargs: float) -> "FurutaParams":
        """A copy with fields multiplied by factors, e.g. ``p.scaled(PAPER_VARIATION)``.

        Unknown field names raise ``ValueError``; a missing field keeps factor 1.
        """
        if factors is not None and not isinstance(factors, Mapping):
            raise ValueError(f"factors must be a mapping like {{'m2': 1.5}} or None; got {type(factors).__name__}")
        merged = {**(factors or {}), **kwargs}
        unknown = sorted(set(merged) - set(FIELDS))
        if unknown:
            raise ValueError(f"scale: unknown field(s) {unknown}; allowed: {list(FIELDS)}")
        for name, value in merged.items():
            check(f"scale.{name}", as_float(f"scale.{name}", value), lambda v: np.isfinite(v) & (v > 0), "finite and > 0")
        return type(self)(**{n: getattr(self, n) * merged.get(n, 1.0) for n in FIELDS})

    def as_dict(self) -> dict[str, float]:
        """The fields as plain floats (for JSON reports); only for unbatched parameters."""
        return {n: float(getattr(self, n)) for n in FIELDS}
