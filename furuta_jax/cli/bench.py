"""The bench commands: ``excite`` (a torque plan for a rig, checked in simulation) and ``identify``
(the plant and friction from a rig's recorded runs)."""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from furuta_jax.cli.checks import _log, check_out
from furuta_jax.cli.options import (CliError, _add_figure_options, _add_plant, _choice, _figure_options, _friction,
                                    _integer, _number, _text)

__all__ = ["add_parsers", "COMMANDS"]

_CSV_HELP = ("CSV with a header row and columns t,u,phi1,phi2 (s, N m applied arm torque held over each sample, rad, "
             "rad; phi2 = 0 upright, pi hanging), uniformly sampled; optionally phi1dot,phi2dot (rad/s); V (volts) "
             "in place of u with --preset for a motor-driven rig")


def _add_rig_source(p: argparse.ArgumentParser, *, identify: bool = False) -> None:
    from furuta_jax.rig.presets import PRESETS

    if identify:
        preset_help = (f"the rig the runs come from ({', '.join(PRESETS)}; docs/presets.md): its motor turns a V column "
                       f"into torque, its g is used, and plant.json names it (default: none)")
        plant_help = ("a plant file of the rig the runs come from (e.g. an earlier identify's plant.json): its rig's motor "
                      "and g as with --preset; replaces --preset (default: none)")
    else:
        preset_help = (f"the rig ({', '.join(PRESETS)}; docs/presets.md): its plant, friction, motor, encoder and "
                       f"sample period (default: the paper's plant, no motor)")
        plant_help = None
    p.add_argument("--preset", type=_choice("--preset", tuple(PRESETS)), default=None, metavar="NAME", help=preset_help)
    _add_plant(p, plant_help)


def add_parsers(sub) -> None:
    """Add the ``excite`` and ``identify`` sub-commands to ``sub``."""
    ex = sub.add_parser("excite", help="a safe excitation torque plan for identifying a rig, checked in simulation",
                        description="Write a multisine arm-torque plan (the pendulum hanging) to --out as CSV: t (s), "
                                    "u (N m), and the simulated response phi1, phi2 (rad; encoder-quantised, V (volts) "
                                    "too for a motor-driven rig), so the file is also a dry run for identify. The plan "
                                    "is simulated on the chosen plant and scaled down until the arm stays within "
                                    "--phi1-max, the pendulum within 1.5 rad of hanging and the motor within its "
                                    "voltage; a figure of the simulated response is written next to it.")
    ex.add_argument("--out", required=True, type=_text("--out"), metavar="RUN_PLAN.csv", help="the plan (written atomically)")
    _add_rig_source(ex)
    ex.add_argument("--friction", type=_friction, default=None, metavar="B1,TC1,B2,TC2",
                    help="joint friction of the simulated plant (N m s/rad, N m, N m s/rad, N m) (default: the preset's "
                         "or plant file's, else none)")
    ex.add_argument("--u-max", type=_number("--u-max"), default=None, metavar="N_M",
                    help="peak arm torque in N m, > 0 (default: half the preset's stall torque; needed without a motor)")
    ex.add_argument("--phi1-max", type=_number("--phi1-max"), default=1.0, metavar="RAD",
                    help="largest arm excursion from its start in rad, > 0 (default: 1)")
    ex.add_argument("--t-final", type=_number("--t-final"), default=10.0, metavar="S", help="length in seconds (default: 10)")
    ex.add_argument("--ts", type=_number("--ts"), default=None, metavar="S",
                    help="sample period in seconds (default: the preset's, else 0.001)")
    ex.add_argument("--f-min", type=_number("--f-min"), default=None, metavar="HZ",
                    help="lowest frequency in Hz (default: a quarter of the hanging pendulum's)")
    ex.add_argument("--f-max", type=_number("--f-max"), default=None, metavar="HZ",
                    help="highest frequency in Hz (default: four times the hanging pendulum's)")
    ex.add_argument("--encoder-counts", type=_integer("--encoder-counts", 4), default=None, metavar="N",
                    help="counts per revolution of the simulated angles, >= 4 (default: the preset's, else exact)")
    ex.add_argument("--noise-std", type=_number("--noise-std", positive=False), default=0.0, metavar="RAD",
                    help="Gaussian noise on the simulated angles in rad, >= 0 (default: 0)")
    ex.add_argument("--seed", type=_integer("--seed", 0, 2**32 - 1), default=0, metavar="N",
                    help="seed of that noise (integer >= 0; default: 0)")
    _add_figure_options(ex)
    ex.add_argument("--no-progress", action="store_true", help="no progress lines on stderr (default: shown)")

    idf = sub.add_parser("identify", help="identify the plant and joint friction from a rig's recorded runs",
                         description="Fit m2, l1, l2, J1, J2 (through the combinations J1 + m2 l1^2, m2 l1 l2, J2 + m2 l2^2, "
                                     "m2 l2^2, m2 l2 g) and viscous and Coulomb friction at both joints to recorded runs by "
                                     "multiple shooting through the simulator (Levenberg-Marquardt, several starts). Writes "
                                     "DIR/plant.json (use it with --plant in every command), DIR/report.md and a figure of "
                                     "measured against predicted angles per run.")
    idf.add_argument("--data", action="append", required=True, type=_text("--data"), metavar="RUN.csv", help=_CSV_HELP + " (repeatable)")
    idf.add_argument("--out", required=True, type=_text("--out"), metavar="DIR", help="output folder (created if missing)")
    idf.add_argument("--check", action="append", default=None, type=_text("--check"), metavar="RUN.csv",
                     help="a held-out run in the same format, predicted with the fitted plant but not fitted: its "
                          "normalised RMS errors go into the report (repeatable; default: none)")
    _add_rig_source(idf, identify=True)
    idf.add_argument("--segment", type=_number("--segment"), default=0.5, metavar="S",
                     help="length of the multiple-shooting segments in seconds (default: 0.5)")
    idf.add_argument("--starts", type=_integer("--starts", 1, 64), default=4, metavar="N",
                     help="optimiser starts, 1 to 64 (default: 4)")
    idf.add_argument("--max-steps", type=_integer("--max-steps", 1, 10_000), default=200, metavar="N",
                     help="most Levenberg-Marquardt steps per start (default: 200)")
    idf.add_argument("--seed", type=_integer("--seed", 0, 2**32 - 1), default=0, metavar="N",
                     help="seed of the starts' perturbations (integer >= 0; default: 0)")
    _add_figure_options(idf)
    idf.add_argument("--no-progress", action="store_true", help="no progress lines on stderr (default: shown)")


def _rig(args):
    from furuta_jax.rig import RigSettings

    try:
        rig = RigSettings(preset=args.preset, plant_file=args.plant_file, friction=getattr(args, "friction", None)).with_preset()
        return rig.validate()
    except ValueError as e:
        raise CliError(str(e)) from None


def _excite(args) -> None:
    import numpy as np

    from furuta_jax.identify.excite import plan_excitation, quantise
    from furuta_jax.model.params import FurutaParams
    from furuta_jax.output.io import write_csv
    from furuta_jax.rig.presets import preset

    rig = _rig(args)
    params = rig.plant(FurutaParams.paper())
    u_max = args.u_max
    if u_max is None:
        if rig.motor is None:
            raise CliError("--u-max is needed (N m) for a plant without a motor (no --preset)")
        u_max = 0.5 * preset(rig.preset).tau_max
    ts = args.ts or rig.ts or 1e-3
    counts = args.encoder_counts or rig.encoder_counts
    out = check_out(args.out, kind="file")
    if out.suffix.lower() != ".csv":
        raise CliError(f"--out must end in .csv; got {args.out!r}")
    log = _log(args)
    log(f"simulating a {args.t_final:g} s multisine plan at Ts = {ts:g} s, peak {u_max:g} N m ...")
    plan = plan_excitation(params, rig.friction or (0.0, 0.0, 0.0, 0.0), u_max=u_max, phi1_max=args.phi1_max,
                           t_final=args.t_final, ts=ts, f_min=args.f_min, f_max=args.f_max, motor=rig.motor)
    rng = np.random.default_rng(args.seed)
    phi1, phi2 = (quantise(plan.states[:, j], counts, args.noise_std, rng) for j in (0, 2))
    header = ["t", "u", "phi1", "phi2"] + (["V"] if plan.volts is not None else [])
    cols = [plan.t, plan.u, phi1, phi2] + ([plan.volts] if plan.volts is not None else [])
    write_csv(out, header, [[repr(float(v)) for v in row] for row in zip(*cols)])
    figure = _figure_options(args)
    fig_path = figure.path(out.parent, out.stem)
    _plan_figure(plan, fig_path, figure.dpi)
    log(f"wrote {out} ({len(plan.t)} samples; peak torque {np.max(np.abs(plan.u)):.4g} N m = {plan.scale:.3g} x "
        f"{u_max:g}; arm within {np.max(np.abs(plan.states[:, 0])):.3g} of {args.phi1_max:g} rad; pendulum within "
        f"{np.max(np.abs(plan.states[:, 2] - math.pi)):.3g} rad of hanging) and {fig_path}")


def _plan_figure(plan, path, dpi) -> None:
    import numpy as np

    from furuta_jax.output.figure import label, save_figure, subplots, torque_limit_lines

    fig, axes = subplots(3, 1, figsize=(9, 7), sharex=True)
    axes[0].plot(plan.t, plan.u, lw=0.8)
    torque_limit_lines(axes[0], plan.limits["u_max"])
    axes[0].set_ylabel(label("u"))
    axes[1].plot(plan.t, plan.states[:, 0], lw=0.8)
    for s in (-1, 1):
        axes[1].axhline(s * plan.limits["phi1_max"], color="k", ls="--", lw=0.8, label="arm limit" if s > 0 else None)
    axes[1].set_ylabel(label("phi1"))
    axes[1].legend(fontsize=8)
    axes[2].plot(plan.t, plan.states[:, 2] - np.pi, lw=0.8)
    axes[2].set_ylabel("pendulum from hanging $\\varphi_2 - \\pi$ (rad)")
    axes[2].set_xlabel(label("t"))
    fig.suptitle(f"excitation plan, simulated: {len(plan.frequencies)} frequencies "
                 f"{plan.frequencies[0]:.3g} to {plan.frequencies[-1]:.3g} Hz", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=dpi)


def _identify(args) -> None:
    from furuta_jax.identify import fit, predict, read_run
    from furuta_jax.identify.report import write_outputs

    rig = _rig(args)
    runs = [read_run(path, motor=rig.motor) for path in args.data]
    held_out = [read_run(path, motor=rig.motor) for path in args.check or ()]
    check_out(args.out, kind="dir")
    log = _log(args)
    g = float(rig.plant(None).g) if rig.preset is not None else 9.81
    log(f"fitting {len(runs)} run(s), {sum(len(r.t) for r in runs)} samples, {args.starts} start(s) ...")
    start = time.perf_counter()
    result = fit(runs, segment=args.segment, starts=args.starts, max_steps=args.max_steps, seed=args.seed, g=g)
    predictions = [predict(result, run) for run in runs]
    checks = [(run, predict(result, run)) for run in held_out]
    seconds = time.perf_counter() - start
    base = args.preset
    if args.plant_file is not None:
        from furuta_jax.rig.presets import preset

        base = preset(args.plant_file).base
    command = "furuta-jax identify " + " ".join(args.argv) if getattr(args, "argv", None) else None
    paths = write_outputs(args.out, result, runs, predictions, preset=base, figure=_figure_options(args), command=command,
                          seconds=seconds, checks=checks)
    worst = max(max(n) for n in result.nrms)
    log(f"fitted in {seconds:.1f} s; worst normalised RMS error of the segments {worst:.2%}"
        + "".join(f"; held out {Path(r.name).name}: {p[1][0]:.2%} (phi1), {p[1][1]:.2%} (phi2)" for r, p in checks)
        + f"; wrote {Path(args.out) / 'plant.json'}, report.md, {len(paths) - 2} figure(s)")


COMMANDS = {"excite": _excite, "identify": _identify}
