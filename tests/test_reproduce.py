"""The claims of report.md are graded from the data (synthetic rows, no simulation)."""

import numpy as np

from furuta_jax.model import paper
from furuta_jax.reproduce.report import claims as _claims
from furuta_jax.sim.result import SimResult, Trajectory


def _rows(scale):
    rows = []
    for (name, ic), table in paper.TABLE1.items():
        rows.append({"controller": name, "ic": ic, "status": "stabilized", "t_event": None, **table})
    rows.append({"controller": "coupled_smc", "ic": "IC2", "status": "singular", "t_event": 0.25,
                 "phi1": paper.TABLE1[("coupled_smc", "IC1")]["phi1"], "phi2": paper.TABLE1[("coupled_smc", "IC1")]["phi2"]})
    for r in rows:  # shrink the NDO-SMC's phi1 indices by `scale`
        if r["controller"] == "ndo_smc":
            r["phi1"] = {k: v * scale for k, v in r["phi1"].items()}
    return rows


def _result(phi1_late):
    t = np.linspace(0.0, 20.0, 21)
    z = np.zeros((2, 21, 4))
    z[:, 15, 0] = phi1_late
    z[:, 2, 0] = 5.0  # early excursions do not count
    traj = Trajectory(np.tile(t, (2, 1)), z, np.zeros((2, 21, 4)), np.zeros((2, 21)), np.zeros((2, 21)))
    return SimResult(np.zeros(2, int), np.full(2, np.nan), np.zeros((2, 2, 4)), np.zeros(2), np.zeros(2), np.zeros(2),
                     np.zeros((2, 4)), traj)


def test_ratio_claim_is_graded_against_the_papers_ratios_and_arm_claim_on_the_late_run():
    for scale, phi1_late, expect in ((1.0, 0.05, True), (2.0, 0.5, False)):
        claims = {c[0].split(" (")[0]: c[1] for c in _claims(_rows(scale), {"ndo_smc": _result(phi1_late)})}
        ratio = next(v for k, v in claims.items() if k.startswith("NDO-SMC's phi1 indices"))
        arm = next(v for k, v in claims.items() if k.startswith("NDO-SMC regulates the arm"))
        assert ratio is expect and arm is expect
