"""Tuned vs untuned NDO-SMC on the QUBE-Servo 2 preset, held-out cases, every rig part on.

Untuned: the preset's redesign (K_LQR, observer poles of the paper's swapped gains,
c1 = 15, c2 = 10, gamma = 0.5). Tuned: experiments/results/qube_servo2_tuned.json (smooth rig
model) and qube_servo2_allparts_tuned.json (every part on). Cases: the held-out cases of
qube_servo2_tuned.json (seed 1, 12 cases). Rig: DC motor 10 V, friction, 2048-count encoders,
Ts = 1 ms, one-sample delay, 1e-3 rad angle noise (seeds 0, 1, 2), filtered velocities; 10 s.
The evaluate path (``furuta_jax.sim.evaluate``, the same as ``furuta-jax evaluate --preset
qube_servo2 --delay --noise-std 1e-3 --noise-seed S``).

Also: the untuned gains with p4 = 50 (1 - 2e-16), the round trip through the tuner's log-gain
parameters, to show how far a case's ITSE moves under a perturbation of 1e-16 with every part on.

Run: ``python -m experiments.qube_servo2_compare``; prints markdown.
"""

import json
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import furuta_jax as fj  # noqa: E402
from furuta_jax.sim.evaluate import controller_from_gains, evaluate_cases  # noqa: E402
from furuta_jax.rig.presets import PRESETS, design_options  # noqa: E402
from furuta_jax.rig import RigSettings  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
NAME = "qube_servo2"
SEEDS = (0, 1, 2)


def untuned():
    d = design_options("ndo_smc", NAME)
    return {"p1": d["p"][0], "p2": d["p"][1], "p3": d["p"][2], "p4": d["p"][3], "c1": d["c1"], "c2": d["c2"],
            "gamma": d["gamma"]}


def row(label, gains, cases, seed):
    rig = RigSettings(preset=NAME, delay=True, noise_std=1e-3, noise_seed=seed).with_preset()
    config = fj.SimConfig(t_final=10.0, solver="lawson_rk4", **rig.sim_kwargs()).validate()
    nominal = PRESETS[NAME].params
    recs = evaluate_cases(controller_from_gains(gains, nominal, preset=NAME), cases, config, nominal=nominal)
    ok = [r for r in recs if r["status"] == "stabilized"]
    bad = sorted({r["status"] for r in recs} - {"stabilized"})
    itse1 = np.array([r["phi1"]["ITSE"] for r in recs])
    itse2 = np.array([r["phi2"]["ITSE"] for r in recs])
    return {"label": label, "seed": seed, "stabilized": f"{len(ok)}/{len(recs)}" + (f" (else {', '.join(bad)})" if bad else ""),
            "itse1": itse1, "itse2": itse2, "chatter": float(np.mean([r["chattering"] for r in recs])),
            "max_u": float(max(r["max_abs_u"] for r in recs))}


def main():
    cases = json.loads((RESULTS / f"{NAME}_tuned.json").read_text())["heldout"]["cases"]
    sets = {"untuned (preset redesign)": untuned()}
    for suffix, label in (("", "tuned, smooth rig model"), ("_allparts", "tuned, every part on")):
        g = json.loads((RESULTS / f"{NAME}{suffix}_tuned.json").read_text())
        sets[label] = {k: g[k] for k in ("p1", "p2", "p3", "p4", "c1", "c2", "gamma")}
    rows = [row(label, gains, cases, seed) for seed in SEEDS for label, gains in sets.items()]
    print("| gains | noise seed | stabilized | mean ITSE phi1 (rad^2 s^2) | mean ITSE phi2 (rad^2 s^2) | "
          "mean chattering (N m/s) | max abs u (N m) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['label']} | {r['seed']} | {r['stabilized']} | {r['itse1'].mean():.4g} | {r['itse2'].mean():.4g} | "
              f"{r['chatter']:.3g} | {r['max_u']:.4g} |")
    for label, gains in sets.items():
        print(f"{label}: " + ", ".join(f"{k} {v:.5g}" for k, v in gains.items()))
    base = row("untuned", untuned(), cases, 0)
    nudged = row("untuned, p4 nudged", {**untuned(), "p4": 50.0 * (1 - 2e-16)}, cases, 0)
    rel = np.abs(nudged["itse1"] + nudged["itse2"] - base["itse1"] - base["itse2"]) / (base["itse1"] + base["itse2"])
    print(f"p4 = 50 (1 - 2e-16), seed 0: per-case |change| of ITSE phi1 + phi2: median {np.median(rel):.2%}, "
          f"max {rel.max():.2%} (stabilized {nudged['stabilized']})")


if __name__ == "__main__":
    main()
