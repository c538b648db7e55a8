"""From hanging to upright: the energy swing-up handing over to the NDO-SMC under a torque limit.

Run 1 (the figure, docs/img/swing_up.png): the paper's varied plant (Section 6 variations),
the paper's disturbances on, the applied torque clipped at U_MAX (the swing-up law clips its
own torque there too), from phi = [0, 0, pi, 0]; Lawson RK4 at dt = 1 ms, 20 s.
Run 2 (the least torque): the same run for a list of torque limits, batched (the limit is a
leaf of the actuator and of the law).
Run 3 (catch set check): the NDO-SMC alone from the 36 corners of the catch set (phi1 = 0 and
+-1.2 rad, the arm rate at +-its bound) under the same limit, 5 s (a necessary check of the hand-over set, not a proof for
its interior; the maps measured the interior at u_max = 2 N m).
Run 4 (if ``--qube``): the QUBE-Servo 2 preset with every rig part on (motor 10 V, friction,
2048-count encoders, Ts = 1 ms, one-sample delay, 1e-3 rad noise, filtered velocities).

Prints the measured numbers (markdown) and writes experiments/results/swing_up.json.
Run: ``python -m experiments.swing_up [--qube]``.
"""

import dataclasses
import itertools
import json
import math
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import furuta_jax as fj  # noqa: E402
from furuta_jax.output.figure import subplots  # noqa: E402
from furuta_jax.rig.actuator import Actuator  # noqa: E402
from furuta_jax.controllers.swing_up import SwingUp, swing_up_criteria, wrap_angle  # noqa: E402
from furuta_jax.sim.simulation import rollout  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
U_MAX = 0.5  # N m
T_FINAL = 20.0
LIMITS = (0.1, 0.125, 0.15, 0.175, 0.2, 0.25, 0.3, 0.5, 1.0, 2.0)
HANGING = jnp.array([0.0, 0.0, math.pi, 0.0])
NOMINAL = fj.FurutaParams.paper()
PLANT = NOMINAL.scaled(fj.PAPER_VARIATION)


def summary(res, t_stop=None):
    """Hand-over time, peak applied torque, final state, late |phi2| of a saved run."""
    tr = res.trajectory
    t, z, u = np.asarray(tr.t), np.asarray(tr.z), np.asarray(tr.u)
    handed = np.asarray(tr.xc[:, 4]) > 0
    k = int(np.argmax(handed)) if handed.any() else None
    late = t >= t[-1] - 5.0
    final = np.asarray(res.final_z).copy()
    final[2] = float(wrap_angle(final[2]))
    return {"status": fj.STATUS_NAMES[int(res.status)], "t_handover_s": None if k is None else float(t[k]),
            "switches": int(np.count_nonzero(np.diff(handed.astype(int)))), "peak_abs_u_Nm": float(np.max(np.abs(u))),
            "max_abs_phi1_rad": float(np.max(np.abs(z[:, 0]))), "final_z_wrapped": [float(v) for v in final],
            "late_max_abs_phi2_rad": float(np.max(np.abs(np.asarray(wrap_angle(z[late, 2]))))),
            "late_rms_u_Nm": float(np.sqrt(np.mean(u[late] ** 2)))}


def figure(res, ctrl, path, title):
    tr = res.trajectory
    t, z, u = np.asarray(tr.t), np.asarray(tr.z), np.asarray(tr.u)
    handed = np.asarray(tr.xc[:, 4]) > 0
    sigma = np.where(handed, np.asarray(jax.vmap(ctrl.sliding_variable)(tr.z)), np.nan)
    fig, ax = subplots(4, 1, figsize=(8, 9), sharex=True)
    ax[0].plot(t, z[:, 0])
    ax[0].set_ylabel("arm angle phi1 (rad)")
    ax[1].plot(t, np.asarray(wrap_angle(z[:, 2])))
    ax[1].set_ylabel("pendulum angle phi2 (rad)\nwrapped to (-pi, pi], 0 upright")
    ax[2].plot(t, u)
    ax[2].set_ylabel("applied torque u (N m)")
    ax[3].plot(t, sigma, label="sliding variable sigma = K z (NDO-SMC)")
    ax[3].step(t, handed.astype(float), where="post", label="mode (0 swing-up, 1 NDO-SMC)")
    ax[3].set_ylabel("sigma (rad-weighted), mode")
    ax[3].legend(loc="lower right", fontsize=8)
    ax[3].set_xlabel("time t (s)")
    if handed.any():
        th = t[int(np.argmax(handed))]
        for a in ax:
            a.axvline(th, color="k", ls="--", lw=0.8)
        ax[0].annotate(f"hand-over t = {th:.2f} s", (th, ax[0].get_ylim()[1]), xytext=(4, -12),
                       textcoords="offset points", fontsize=8)
    ax[0].set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def least_torque(ctrl, config):
    """Status of the run from hanging for every limit in LIMITS (one vmapped call)."""

    def one(u_max):
        c = dataclasses.replace(ctrl, u_limit=u_max)
        cfg = dataclasses.replace(config, actuator=Actuator(u_max=u_max), save_every=None)
        return rollout(c, PLANT, HANGING, cfg).status

    status = jax.jit(jax.vmap(one))(jnp.asarray(LIMITS))
    return {f"{u:g}": fj.STATUS_NAMES[int(s)] for u, s in zip(LIMITS, status)}


def catch_box_check(ctrl, plant, config):
    """The NDO-SMC alone from the corners of the catch set (phi1 in {0, +-1.2} rad), 5 s."""
    a, r, w = float(ctrl.catch_angle), float(ctrl.catch_rate), float(ctrl.catch_arm_rate)
    corners = [[p1, s1 * w, s2 * x, s2 * y] for p1 in (0.0, -1.2, 1.2) for s1, s2 in itertools.product((-1, 1), repeat=2)
               for x, y in ((a, -r), (a, 0.0), (0.0, -r))]  # the corners with phi2 phi2dot <= 0
    config = dataclasses.replace(config, t_final=5.0, save_every=None, criteria=fj.StatusCriteria())
    res = fj.simulate_batch(ctrl.balance, plant, np.array(corners), config)
    failed = [c for c, s in zip(corners, res.status) if fj.STATUS_NAMES[int(s)] != "stabilized"]
    return {"box": {"catch_angle_rad": a, "catch_rate_rad_s": r, "catch_arm_rate_rad_s": w},
            "corners": len(corners), "failed_corners": failed}


def qube_run():
    from furuta_jax.rig.presets import PRESETS, make_controller
    from furuta_jax.rig import RigSettings

    p = PRESETS["qube_servo2"]
    rig = RigSettings(preset="qube_servo2", delay=True, noise_std=1e-3, noise_seed=0).with_preset()
    ctrl = make_controller("swing_up", "qube_servo2", u_limit=p.tau_max)
    config = fj.SimConfig(t_final=T_FINAL, solver="lawson_rk4", save_every=10, criteria=swing_up_criteria(),
                          **rig.sim_kwargs()).validate()
    res = fj.simulate(ctrl, p.params, HANGING, config)
    figure(res, ctrl, ROOT / "docs/img/swing_up_qube.png",
           "QUBE-Servo 2 preset, every rig part on: 10 V motor, friction, 2048 counts/rev,\n"
           "Ts = 1 ms, one-sample delay, 1e-3 rad noise, filtered velocities")
    return {"rig": rig.to_json(), "tau_max_Nm": p.tau_max, **summary(res),
            "catch_box": catch_box_check(ctrl, p.params, config)}


def main():
    ctrl = SwingUp(balance=fj.NdoSmc.paper(), params=NOMINAL, u_limit=U_MAX)
    config = fj.SimConfig(t_final=T_FINAL, solver="lawson_rk4", save_every=10, actuator=Actuator(u_max=U_MAX),
                          criteria=swing_up_criteria()).validate()
    res = fj.simulate(ctrl, PLANT, HANGING, config)
    out = {"u_max_Nm": U_MAX, "paper_varied": summary(res)}
    figure(res, ctrl, ROOT / "docs/img/swing_up.png",
           f"Swing-up + NDO-SMC from phi2 = pi: paper's varied plant, disturbances on, |u| <= {U_MAX} N m")
    out["least_torque"] = least_torque(ctrl, config)
    out["catch_box"] = catch_box_check(ctrl, PLANT, config)
    if "--qube" in sys.argv:
        out["qube_servo2"] = qube_run()
    (ROOT / "experiments/results").mkdir(exist_ok=True)
    (ROOT / "experiments/results/swing_up.json").write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
