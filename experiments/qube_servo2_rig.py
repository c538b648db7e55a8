"""The QUBE-Servo 2 preset with every rig part on: the redesigned NDO-SMC, LQR and coupled SMC.

Plant: ``--preset qube_servo2`` (nominal, no variations), DC motor with the 10 V limit,
viscous friction, 2048-count encoders, Ts = 1 ms with a one-sample delay, 1e-3 rad angle
noise, filtered velocities. Initial condition phi1(0) = 0.5 rad, phi2(0) = 0.2 rad, 10 s.
Disturbance: the paper's sinusoids (rad/s^2) scaled by the ratio of the rigs' input
authorities, |B1| tau_max (QUBE) over |B1| 1 N m (paper's (32)), see docs/presets.md.

Run: ``python -m experiments.qube_servo2_rig [t_final]``.
"""

import sys

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import furuta_jax as fj  # noqa: E402
from furuta_jax.model import paper  # noqa: E402
from furuta_jax.rig.presets import PRESETS, design_options, make_controller  # noqa: E402
from furuta_jax.rig import RigSettings  # noqa: E402
from furuta_jax.sim.metrics import result_records  # noqa: E402

T_FINAL = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
P = PRESETS["qube_servo2"]
B = design_options("lqr", "qube_servo2")  # K only; the linearization:
A_q, B_q = (np.asarray(m) for m in fj.linearize(P.params))
SCALE = abs(B_q[1]) * P.tau_max / (abs(paper.B[1]) * 1.0)
rig = RigSettings(preset="qube_servo2", delay=True, noise_std=1e-3, noise_seed=0, velocity="filter").with_preset()
config = fj.SimConfig(t_final=T_FINAL, dt=1e-3, solver="lawson_rk4",
                      disturbance=fj.Sinusoids(amplitude=(SCALE * 1.0, SCALE * 0.5)), **rig.sim_kwargs()).validate()
z0 = np.array([[0.5, 0.0, 0.2, 0.0]])
print(f"rig: {rig.to_json()}")
print(f"linearization A[1,2] {A_q[1, 2]:.4g}, A[3,2] {A_q[3, 2]:.4g}, B {B_q[1]:.4g}, {B_q[3]:.4g}; "
      f"tau_max {P.tau_max:.4g} N m; disturbance scale {SCALE:.4g}")
print("| controller | status | t_event (s) | phi1 ITSE | phi2 ITSE | max abs u (N m) |")
print("|---|---|---|---|---|---|")
for name in ("ndo_smc", "lqr", "coupled_smc"):
    ctrl = make_controller(name, "qube_servo2")
    res = fj.simulate_batch(ctrl, P.params, z0, config, disturbance_scale=np.ones(1))
    r = result_records(res)[0]
    te = "-" if r["t_event"] is None else f"{r['t_event']:.3g}"
    print(f"| {name} | {r['status']} | {te} | {r['phi1']['ITSE']:.4g} | {r['phi2']['ITSE']:.4g} | {r['max_abs_u']:.4g} |")
