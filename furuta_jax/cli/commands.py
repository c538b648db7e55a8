"""The commands: reproduce, evaluate, map, tune, animate (parsed arguments -> files)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from furuta_jax.cli.checks import (_default_dt, _log, _precheck, check_horizon, check_out, rule_step, sim_config,
                                   warn_accuracy)
from furuta_jax.cli.input_checks import check_out_apart
from furuta_jax.rig import RIG_KEYS, rig_from_args
from furuta_jax.cli.options import CliError, MAX_GRID, MAX_RIG_DRAWS, MAX_SIMULATIONS, MAX_TUNE_CASES, MAX_TUNE_STEPS, _figure_options
from furuta_jax.cli.search_options import SEARCH_FLAGS

def _registered_names(names) -> tuple[str, ...]:
    from furuta_jax.controllers.registry import controller_names

    for name in names:
        if name not in controller_names():
            raise CliError(f"--controller must be one of {list(controller_names())}; got {name!r}")
    return tuple(dict.fromkeys(names))


def _reproduce(args) -> None:
    from furuta_jax.reproduce import ReproduceOptions, reproduce

    rig = rig_from_args(args)
    opts = ReproduceOptions(t_final=args.t_final, dt=args.dt, solver=args.solver, reference=args.reference,
                            Omega=args.omega, assignment=args.assignment, compensation=args.compensation, K=args.K,
                            variations=not args.nominal, disturbance=not args.no_disturbance,
                            sensitivity=not args.no_sensitivity, budget=not args.no_budget, rig=rig,
                            extra_controllers=_registered_names(args.controller or ()))
    for name, controller in opts.controllers().items():  # validate dt / horizon / rig before any work
        config = opts.config(name=name)
        sim_config(t_final=args.t_final, dt=config.dt, solver=config.solver.name, rig=rig)
        warn_accuracy([controller], config)  # the step rule is checked by the batched runs, before any file
    check_out(args.out, kind="dir")
    reproduce(args.out, opts, log=_log(args), figure=_figure_options(args))


def _read_gains(path, option: str = "--gains", raw: bool = False):
    """The GAINS.json object of a gains file (``raw``: also the file's contents as read)."""
    from furuta_jax.output.io import read_json
    from furuta_jax.sim.gains import gains_from_file

    data = read_json(path, option)
    try:
        gains = gains_from_file(data)
    except ValueError as e:
        raise CliError(f"{option}: {path}: {e}") from None
    return (gains, data) if raw else gains


def _ic_cases(ics, nominal: bool, no_disturbance: bool) -> list[dict]:
    """CASES.json objects for ``--ic`` values: the paper's varied plant unless ``nominal``."""
    from furuta_jax.maps import parse_ic
    from furuta_jax.model.params import PAPER_VARIATION

    try:
        return [{"ic": list(parse_ic(text, "--ic")), "scale": {} if nominal else dict(PAPER_VARIATION),
                 "disturbance_scale": 0.0 if no_disturbance else 1.0} for text in ics]
    except ValueError as e:
        raise CliError(str(e)) from None


def _case_table(records: list[dict], limit: int = 40) -> str:
    """One line per case: status, t_event, the ITSE of both angles and max |u|."""
    def num(v, fmt):
        return "-" if v is None else format(v, fmt)

    lines = [f"{'case':>5}  {'status':<10} {'t_event (s)':>11} {'ITSE phi1 (rad^2 s^2)':>21} "
             f"{'ITSE phi2 (rad^2 s^2)':>21} {'max |u| (N m)':>13}"]
    for i, r in enumerate(records[:limit]):
        lines.append(f"{i:>5}  {r['status']:<10} {num(r['t_event'], '.3f'):>11} {num(r['phi1']['ITSE'], '.4g'):>21} "
                     f"{num(r['phi2']['ITSE'], '.4g'):>21} {num(r['max_abs_u'], '.4g'):>13}")
    if len(records) > limit:
        lines.append(f"... {len(records) - limit} more case(s) in the output file")
    if hasattr(records, "status_counts"):  # a lazy sequence (evaluate_cases(lazy=True)): counted on its arrays
        counts = records.status_counts()
    else:
        counts: dict[str, int] = {}
        for r in records:
            counts[r["status"]] = counts.get(r["status"], 0) + 1
    lines.append("status: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    return "\n".join(lines)


def _evaluate(args) -> None:
    import jax.numpy as jnp

    from furuta_jax.sim.evaluate import controller_from_gains, evaluate_cases, parse_cases
    from furuta_jax.sim.gains import gains_controller_name, resolved_gains
    from furuta_jax.output.io import package_version, read_json, SCHEMA_VERSION
    from furuta_jax.model.params import FurutaParams

    if (args.cases is None) == (not args.ic):
        raise CliError("--cases: give a CASES.json file or one or more --ic, not both" if args.ic
                       else "--cases: give a CASES.json file or one or more --ic initial conditions")
    dt = args.dt if args.dt is not None else _default_dt(args.solver)
    rig = rig_from_args(args)
    config = sim_config(t_final=args.t_final, dt=dt, solver=args.solver, rig=rig)
    nominal = rig.plant(FurutaParams.paper())
    gains, given = _read_gains(args.gains, raw=True) if args.gains else ({"controller": "ndo_smc"}, None)
    cases = read_json(args.cases, "--cases") if args.cases else _ic_cases(args.ic, args.nominal, args.no_disturbance)
    try:
        name = gains_controller_name(gains)
        controller = controller_from_gains(gains, nominal, preset=rig.preset)
    except ValueError as e:
        raise CliError(f"--gains: {e}") from None
    try:
        plants, _, _ = parse_cases(cases, nominal)
    except ValueError as e:
        raise CliError(f"--cases: {e}") from None
    shorter = None if args.dt is not None else rule_step([controller], config, plants)
    if shorter is not None:
        _log(args)(f"--dt {shorter:g} s: the step-size rule's step for these gains and cases (the default "
                   f"{dt:g} s is too long for them; give --dt to choose)")
        dt, config = shorter, sim_config(t_final=args.t_final, dt=shorter, solver=args.solver, rig=rig)
    _precheck([controller], config, plants)
    check_out(args.out, kind="file")
    from furuta_jax.output.progress import compile_notice

    compile_notice(("evaluate", type(controller).__name__), f"the simulation of {len(cases)} case(s)", 5.0,
                   enabled=not args.no_progress)
    records = evaluate_cases(controller, cases, config, dtype=getattr(jnp, args.dtype), nominal=nominal, lazy=True)
    document = {
        "schema_version": SCHEMA_VERSION,
        "furuta_jax_version": package_version(),
        "inputs": {"gains_file": None if args.gains is None else str(args.gains), "gains": given,
                   "cases_file": None if args.cases is None else str(args.cases), "cases": cases},
        "config": {"t_final": args.t_final, "dt": dt, "solver": args.solver, "dtype": args.dtype,
                   "n_steps": config.n_steps, **rig.to_json()},
        "resolved": {"controller": name, "gains": resolved_gains(name, controller), "nominal_plant": nominal.as_dict(),
                     "rig": rig.to_json()},
        "results": records,
    }
    from furuta_jax.output.json_stream import write_json_items

    write_json_items(args.out, document, "results", records)  # one record at a time: a million cases fit in memory
    print(_case_table(records), flush=True)
    _log(args)(f"wrote {len(records)} result(s) to {args.out}")


def _map(args) -> None:
    from furuta_jax import maps

    rig = rig_from_args(args)
    # Checked first at the solver's default step: messages name --ts, --t-final, --dt.
    sim_config(t_final=args.t_final, dt=args.dt if args.dt is not None else _default_dt(args.solver), solver=args.solver, rig=rig)
    grid = maps.parse_grid(args.grid)
    for n in (grid if isinstance(grid, tuple) else (grid,)):
        if n > MAX_GRID:
            raise CliError(f"--grid: at most {MAX_GRID} points per axis; got {n}")
    gains = _read_gains(args.gains) if args.gains else None
    controller = args.controller or "ndo_smc"
    if gains is not None and args.controller is not None:
        named = gains.get("controller", "ndo_smc")
        if named != args.controller:
            raise CliError(f"--controller {args.controller} differs from the controller of --gains ({named}); give one of them")
    spec = maps.MapSpec(
        axes=tuple(a.strip() for a in args.axes.split(",")), ranges=maps.parse_ranges(args.range),
        fixed=maps.parse_fixed(args.fixed), grid=grid,
        ics=tuple(maps.parse_ic(t) for t in args.ic) if args.ic else None, controller=controller, gains=gains,
        variations=not args.nominal, disturbance=not args.no_disturbance, t_final=args.t_final, dt=args.dt,
        solver=args.solver, Omega=args.omega, assignment=args.assignment, compensation=args.compensation, K=args.K,
        param_samples=args.param_samples, spread=args.spread, seed=args.seed, chunk_size=args.batch_size,
        rig=rig,
    )
    # before the step-size rule, which sizes the step of every plant draw (seconds for a million)
    n_points = len(spec.ics) if spec.ics is not None else spec.grid_shape[0] * spec.grid_shape[1]
    if n_points * spec.n_draws > MAX_SIMULATIONS:
        option = "--param-samples" if spec.n_draws > 1 else "--grid"
        raise CliError(f"{option}: {n_points} points x {spec.n_draws} plant draws is {n_points * spec.n_draws} "
                       f"simulations; at most {MAX_SIMULATIONS}")
    _compile_ahead(args, spec)  # the map's program compiles in the background while the rule and the checks run
    spec = spec.validate()  # without --dt: the step-size rule's step (lawson_rk4, furuta_jax.sim.stepsize) or 5e-5 (rk4)
    config = sim_config(t_final=args.t_final, dt=spec.dt, solver=args.solver, rig=rig)
    _precheck([spec.build_controller(name) for name in spec.controller_names()], config, spec.draws()[1])
    check_out(args.out, kind="dir")
    if args.resume:
        _check_map_resume(spec, Path(args.out))
    log = _log(args)
    summary = maps.run_map(args.out, spec, resume=args.resume, progress=not args.no_progress, log=log,
                           figure=_figure_options(args))
    fractions = ", ".join(f"{k} {100 * v:.1f} %" for k, v in summary["stabilized_fraction"].items())
    if summary["written"]:  # several hosts: process 0 writes
        log(f"wrote {args.out}/ in {summary['wall_s']:.1f} s; stabilized: {fractions}")


def _compile_ahead(args, spec) -> None:
    """Start compiling the map's program in the background (:mod:`furuta_jax.maps.speculate`), unless
    the run resumes or a later check fails anyway (an error message does not wait for a compilation)."""
    from furuta_jax.maps import speculate

    if args.resume:
        return
    n_points = len(spec.ics) if spec.ics is not None else spec.grid_shape[0] * spec.grid_shape[1]
    if n_points * spec.n_draws > MAX_SIMULATIONS:
        return
    try:
        check_out(args.out, kind="dir")
    except CliError:
        return
    speculate.compile_ahead(spec)


def _check_map_resume(spec, out: Path) -> None:
    """Refuse ``--resume`` onto batches of another configuration now, before any progress line."""
    import json

    resolved = spec.resolved()
    for name in spec.controller_names():
        meta = out / name / "chunks" / "meta.json"
        if not meta.is_file():
            continue
        try:
            old = json.loads(meta.read_text(encoding="utf-8")).get("fingerprint")
        except (OSError, ValueError, AttributeError):
            continue  # unreadable: the map's own check decides
        if old != resolved.fingerprint(name):
            raise CliError(f"--resume: the batches in {meta.parent} were computed with another configuration; "
                           f"rerun without --resume or with the same options")


_TUNE_FLAGS = {"tune": "tune", "K": "K", "steps": "steps", "learning_rate": "learning_rate", "optimizer": "optimizer",
               "schedule": "schedule", "clip": "clip", "grad_mode": "grad_mode", "penalty": "penalty",
               "train_cases": "train_cases", "heldout_cases": "heldout_cases", "seed": "train_seed",
               "heldout_seed": "heldout_seed", "t_final": "t_final", "dt": "dt", "solver": "solver",
               "chunk_steps": "chunk", "checkpoint_every": "checkpoint_every", "map_grid": "map_grid",
               "objective": "objective", "alpha": "alpha", "temperature": "temperature",
               "rig_draws": "rig_draws", "friction_spread": "friction_spread", "noise_seeds": "noise_seeds",
               "delay_fraction": "delay_fraction",
               **{key: key for key in RIG_KEYS if key != "motor"}, **SEARCH_FLAGS}
"""tune option dests -> ``tuning.TuneConfig`` fields."""


def _weights(items) -> dict[str, float]:
    from furuta_jax.tuning.config import parse_weights

    try:
        return parse_weights(items)
    except ValueError as e:
        raise CliError(str(e)) from None


def _tune_config(args):
    """The run's ``TuneConfig``: the --config file (or, with --resume, DIR/config.json), then the flags."""
    from furuta_jax.output.io import read_json
    from furuta_jax.tuning import TuneConfig

    data: dict[str, Any] = dict(args.settings)
    stored = args.config is None and args.resume and (Path(args.out) / "config.json").is_file()
    if stored:
        data = read_json(Path(args.out) / "config.json", "--resume config")
    if "dt" not in data and args.dt is None and "solver" in data:
        data["dt"] = _default_dt(data["solver"])
    flags = {key: getattr(args, attr) for attr, key in _TUNE_FLAGS.items() if getattr(args, attr, None) is not None}
    if args.solver is not None and args.dt is None and "dt" not in data:
        flags["dt"] = _default_dt(args.solver)
    merged = {"t_final": TuneConfig.t_final, "dt": TuneConfig.dt, **data, **flags}
    if all(isinstance(merged[k], (int, float)) and not isinstance(merged[k], bool) and merged[k] > 0 for k in ("t_final", "dt")):
        check_horizon(float(merged["t_final"]), float(merged["dt"]))  # before TuneConfig counts the steps
    # A run folder's config.json without "search" was run with the search of that time (adam).
    base = (TuneConfig.from_stored if stored else TuneConfig.from_dict)(data, where=args.config or "config")
    weights = _weights(args.weight)
    if weights:
        flags["weights"] = {**base.weights, **weights}
    cfg = TuneConfig.from_dict({**base.as_dict(), **flags}, where="flags")
    for option, value, cap in (("--steps", cfg.steps, MAX_TUNE_STEPS), ("--train-cases", cfg.train_cases, MAX_TUNE_CASES),
                               ("--heldout-cases", cfg.heldout_cases, MAX_TUNE_CASES), ("--map-grid", cfg.map_grid, MAX_GRID),
                               ("--train-cases", cfg.hard_train_cases, MAX_TUNE_CASES),
                               ("--heldout-cases", cfg.hard_heldout_cases, MAX_TUNE_CASES),
                               ("--rig-draws", cfg.rig_draws, MAX_RIG_DRAWS)):
        if value > cap:  # the same caps as the flags, for values from --config or --resume
            raise CliError(f"{option} must be at most {cap}; got {value}")
    return cfg


def _tune(args) -> None:
    from furuta_jax.tuning import tune

    cfg = _tune_config(args)
    config = sim_config(t_final=float(cfg.t_final), dt=float(cfg.dt), solver=cfg.solver, chunk=int(cfg.chunk),
                        checkpoint=True, rig=cfg.rig)
    warn_accuracy([cfg.start_controller()], config)
    check_out(args.out, kind="dir")
    log = _log(args)
    command = "furuta-jax tune " + " ".join(args.argv) if getattr(args, "argv", None) else None
    figure = _figure_options(args)
    tune(cfg, args.out, resume=args.resume, progress=not args.no_progress, log=log, command=command, figure=figure)
    log(f"wrote {Path(args.out) / 'tuned.json'}, comparison.md, loss.{figure.format}")


def _animate(args) -> None:
    import numpy as np

    from furuta_jax.output import animation
    from furuta_jax.output.figure import run_subtitle
    from furuta_jax.maps import parse_ic
    from furuta_jax.model.params import PAPER_VARIATION, FurutaParams
    from furuta_jax.rig.presets import make_controller
    from furuta_jax.controllers.registry import controller_label
    from furuta_jax.sim.simulation import simulate_batch

    from furuta_jax.controllers.registry import controller_names

    from furuta_jax.sim.gains import controller_from_gains

    chosen = args.controller if args.controller is not None else ([] if args.gains else ["ndo_smc", "coupled_smc"])
    given = [n.strip() for item in chosen for n in item.split(",") if n.strip()]
    for name in given:
        if name not in controller_names():
            raise CliError(f"--controller must be one of {list(controller_names())}; got {name!r}")
    names = list(dict.fromkeys(given))
    if len(names) != len(given):
        raise CliError(f"--controller: each controller at most once; got {' '.join(given)}")
    gain_files = list(args.gains or [])
    if not names and not gain_files:
        raise CliError(f"--controller: give one or more names of {list(controller_names())} (or --gains FILE); got "
                       f"{' '.join(chosen)!r}")
    if len(names) + len(gain_files) > animation.MAX_PANELS:
        raise CliError(f"--controller, --gains: at most {animation.MAX_PANELS} panels side by side; "
                       f"got {len(names) + len(gain_files)}")
    z0 = np.asarray(parse_ic(args.ic, "--ic"), dtype=float)
    dt = args.dt if args.dt is not None else _default_dt(args.solver)
    check_horizon(args.t_final, dt)
    rig = rig_from_args(args)

    def configured(dt):  # record often enough for every frame and for smooth u and sigma curves (at most every 0.01 s)
        return sim_config(t_final=args.t_final, dt=dt, solver=args.solver, rig=rig,
                          save_every=max(1, int(round(min(0.01, args.speed / args.fps) / dt))))

    config = configured(dt)
    nominal = rig.plant(FurutaParams.paper())
    plant = nominal if args.nominal else nominal.scaled(PAPER_VARIATION)
    controllers = {controller_label(name): make_controller(name, rig.preset) for name in names}
    for path in gain_files:
        label = Path(path).stem
        if label in controllers:
            raise CliError(f"--gains: two panels named {label!r}; rename one of the files")
        try:
            controllers[label] = controller_from_gains(_read_gains(path), nominal, preset=rig.preset)
        except ValueError as e:
            raise CliError(f"--gains {path}: {e}") from None
    shorter = None if args.dt is not None else rule_step(list(controllers.values()), config, plant)
    if shorter is not None:  # a stiff gains file: the rule's shorter step, as evaluate takes
        dt, config = shorter, configured(shorter)
    try:
        animation.check_output(args.out, what="--out")
    except ValueError as e:
        raise CliError(str(e)) from None
    check_out(args.out, kind="file")
    n_frames = animation.frame_count(args.t_final, args.fps, args.speed)
    if n_frames > animation.MAX_FRAMES:
        raise CliError(f"--t-final: {args.t_final:g} s at --fps {args.fps} and --speed {args.speed:g} is more than "
                       f"{animation.MAX_FRAMES} frames; shorten --t-final, lower --fps or raise --speed")
    try:
        animation.check_memory(n_frames, len(controllers), args.dpi, Path(args.out).suffix.lower())
    except ValueError as e:
        raise CliError(f"--dpi, --fps, --t-final, --speed: {e}") from None
    _precheck(controllers.values(), config, plant)
    log = _log(args)
    log(f"simulating {', '.join(controllers)} from z(0) = [{', '.join(f'{v:.3g}' for v in z0)}] "
        f"({args.t_final:g} s, {args.solver} dt = {dt:g} s) ...")
    import jax

    results = {}
    for label, controller in controllers.items():  # each labelled by its own status rules, as evaluate labels it
        batch = simulate_batch(controller, plant, z0[None], config, disturbance_scale=np.array([0.0 if args.no_disturbance else 1.0]))
        results[label] = jax.tree_util.tree_map(lambda a: a[0], batch)
    t_end = max(float(r.trajectory.t[-1]) for r in results.values())
    n_frames = len(animation.frame_times(t_end, args.fps, args.speed))
    log(f"drawing {n_frames} frames ...")
    subtitle = run_subtitle(rig, variations=not args.nominal, disturbance=not args.no_disturbance)
    animation.animate(results, args.out, params=plant, fps=args.fps, dpi=args.dpi, speed=args.speed, subtitle=subtitle,
                      u_max=rig.u_max)
    status = ", ".join(f"{label} {r.status_names()}" for label, r in results.items())
    log(f"wrote {args.out} ({n_frames} frames at {args.fps} fps); {status}")


def _apart(name: str, run):
    """``run`` after :func:`furuta_jax.cli.input_checks.check_out_apart` (no output overwrites an input)."""
    def command(args) -> None:
        check_out_apart(args, name)
        run(args)

    command.__name__ = run.__name__
    return command


COMMANDS = {"reproduce": _reproduce, "evaluate": _evaluate, "map": _map, "tune": _tune, "animate": _animate}
from furuta_jax.cli.export_command import export_command  # noqa: E402 (after the commands it may call)
from furuta_jax.cli.bench import COMMANDS as _BENCH_COMMANDS  # noqa: E402 (excite, identify)

COMMANDS.update(_BENCH_COMMANDS, export=export_command)
COMMANDS = {name: _apart(name, run) for name, run in COMMANDS.items()}
