"""``furuta-jax export``: the sampled-data controller of a gains file as C99 or Python for a rig."""

from __future__ import annotations

import argparse

from furuta_jax.cli.options import CliError, _choice, _number, _text

__all__ = ["add_export_parser", "export_command"]


def add_export_parser(sub) -> None:
    """The ``export`` sub-command's parser."""
    from furuta_jax.export import TARGETS
    from furuta_jax.rig.presets import PRESETS

    ex = sub.add_parser("export", help="write the sampled controller as C or Python code for a rig",
                        description="Write the controller that a --ts simulation runs (velocity filter, control law, "
                                    "observer discretised exactly for the zero-order hold, torque limit; the swing-up's "
                                    "hand-over) as furuta_controller.h/.c (C99, --target c) or furuta_controller.py "
                                    "(standard library, --target python). Inputs: the encoder angles in rad at every "
                                    "sample (phi2 = 0 upright); output: the torque in N m to hold until the next "
                                    "sample. See docs/guide/export.md.")
    ex.add_argument("--gains", type=_text("--gains"), default=None, metavar="FILE",
                    help="the controller and its gains: a GAINS.json, a tuning result or an evaluate output "
                         "(default: the NDO-SMC's design, the paper's or the --preset redesign)")
    ex.add_argument("--target", type=_choice("--target", TARGETS), required=True, metavar="LANG",
                    help=f"the language of the files: {', '.join(TARGETS)}")
    ex.add_argument("--out", required=True, type=_text("--out"), metavar="DIR", help="output folder (created if missing)")
    ex.add_argument("--ts", type=_number("--ts"), default=None, metavar="S",
                    help="sample period in seconds, > 0 (default: the --preset's; required without one)")
    ex.add_argument("--u-max", type=_number("--u-max"), default=None, metavar="N_M",
                    help="torque limit in N m, > 0: the torque is clipped to it and the observer is driven by the "
                         "clipped torque (default: unlimited)")
    ex.add_argument("--cutoff-hz", type=_number("--cutoff-hz"), default=None, metavar="HZ",
                    help="corner frequency of the velocity filter in Hz, > 0 (default: the simulation's, 50)")
    ex.add_argument("--preset", type=_choice("--preset", tuple(PRESETS)), default=None, metavar="NAME",
                    help=f"the rig ({', '.join(PRESETS)}; docs/presets.md): its plant, sample period and the "
                         f"controllers redesigned for it (default: the paper's plant)")
    ex.add_argument("--arm-inertia", type=_choice("--arm-inertia", ("rod-end", "published")), default=None,
                    metavar="READING", help="the preset's arm inertia: rod-end or published (needs --preset; "
                                            "docs/presets.md; default: rod-end)")
    ex.add_argument("--plant", type=_text("--plant"), default=None, metavar="FILE.json",
                    help="the nominal plant: a plant file (m2, l1, l2, J1, J2 in SI units, e.g. a fitted plant.json); "
                         "the coupled SMC and the swing-up law are built on it, and with --preset the redesign is made "
                         "on it (default: the --preset's or the paper's)")
    ex.set_defaults(config=None)


def export_command(args: argparse.Namespace) -> None:
    """Write the files and print one line per file."""
    from furuta_jax.cli.checks import check_out
    from furuta_jax.cli.commands import _read_gains
    from furuta_jax.export import SampledController, write_controller
    from furuta_jax.model.params import FurutaParams
    from furuta_jax.rig.plant_file import read_plant
    from furuta_jax.rig.presets import preset, preset_plant
    from furuta_jax.rig.sensors import Sensors
    from furuta_jax.sim.gains import controller_from_gains

    rig = None if args.preset is None else preset(args.preset)
    if args.arm_inertia is not None and rig is None:
        raise CliError("--arm-inertia requires --preset (it picks a reading of the preset's arm inertia)")
    nominal = FurutaParams.paper() if rig is None else preset_plant(args.preset, args.arm_inertia)
    if args.plant is not None:
        nominal, _ = read_plant(args.plant)
    ts = args.ts if args.ts is not None else (None if rig is None else rig.ts)
    if ts is None:
        raise CliError("--ts: give the sample period in seconds (or a --preset that has one)")
    gains = _read_gains(args.gains) if args.gains else {"controller": "ndo_smc"}
    try:
        controller = controller_from_gains(gains, nominal, preset=args.preset)
    except ValueError as e:
        raise CliError(f"--gains: {e}") from None
    sampled = SampledController(controller, Ts=float(ts),
                                cutoff_hz=Sensors().cutoff_hz if args.cutoff_hz is None else float(args.cutoff_hz),
                                u_max=float("inf") if args.u_max is None else float(args.u_max))
    check_out(args.out, kind="dir")
    try:
        files = write_controller(sampled, args.target, args.out)
    except ValueError as e:
        raise CliError(f"--gains: {e}") from None
    for path in files:
        print(f"wrote {path}")
