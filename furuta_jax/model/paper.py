"""Numbers printed in the paper (Section 6 and Table 1), kept verbatim for comparison.

These are data, not interpretations: every choice the paper leaves open lives with the
code that makes it (see README, "Interpretation choices").
"""

from __future__ import annotations

import numpy as np

A = np.array(
    [[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -4.8733, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 74.5197, 0.0]]
)
"""State matrix (32) at the upright equilibrium, state [phi1, phi1dot, phi2, phi2dot]."""
B = np.array([0.0, 55.3820, 0.0, -81.7971])
"""Input vector (32) for the arm torque u (N m)."""
K = np.array([-0.078, -0.075, -3.102, -0.181])
"""Printed sliding-surface gains [K1, K2, K3, K4]."""
Q = 1e-2 * np.diag([10.0, 0.1, 1.0, 0.5])
"""Printed LQR state weight."""
R = 12.0
"""Printed LQR input weight."""
P_GAINS = (600.0, 28000.0, 50.0, 1500.0)
"""Observer gains p1..p4."""
C1, C2, GAMMA = 15.0, 10.0, 0.5
"""Switching gains c1, c2 and the power-rate exponent gamma."""
IC1 = np.array([1.1, 0.0, 0.5, 0.0])
IC2 = np.array([np.pi, 0.0, 1.1, 0.0])
INITIAL_CONDITIONS = {"IC1": IC1, "IC2": IC2}
"""The initial states IC-(1) and IC-(2), [phi1, phi1dot, phi2, phi2dot] (rad, rad/s)."""
COUPLED_SMC = {"c_p": 0.3, "c_c": 3.1077, "lam": 0.1, "k": 20.0}
"""Coupled SMC constants of reference [23] as printed in Section 6."""

INDICES = ("IAE", "ITAE", "ISE", "ITSE")
TABLE1 = {
    ("ndo_smc", "IC1"): {
        "phi1": dict(zip(INDICES, (5.999, 14.94, 9.618, 10.92))),
        "phi2": dict(zip(INDICES, (0.538, 4.023, 0.04043, 0.1109))),
    },
    ("ndo_smc", "IC2"): {
        "phi1": dict(zip(INDICES, (23.22, 44.06, 163.5, 200.0))),
        "phi2": dict(zip(INDICES, (1.474, 5.033, 1.06, 0.6644))),
    },
    ("coupled_smc", "IC1"): {
        "phi1": dict(zip(INDICES, (102.8, 809.9, 716.6, 4327.0))),
        "phi2": dict(zip(INDICES, (0.6171, 3.939, 0.06258, 0.1102))),
    },
}
"""Table 1 of the paper, keyed by (controller, IC)."""
