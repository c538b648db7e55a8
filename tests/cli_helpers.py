"""Calling the CLI in-process from tests."""

import json

from furuta_jax.cli import main

GAINS = {"p1": 600, "p2": 28000, "p3": 50, "p4": 1500, "c1": 15, "c2": 10, "gamma": 0.5}
"""The paper's NDO-SMC gains as an ``evaluate --gains`` file."""


def run_cli(args):
    try:
        return main(args)
    except SystemExit as e:  # argparse-level errors
        return e.code


def captured_config(command, monkeypatch, tmp_path, flags, gains=None, tune_settings=None):
    """The SimConfig the command would simulate with (its work function replaced by a recorder).

    ``gains``: the evaluate GAINS.json (default :data:`GAINS`); ``tune_settings``: a tune
    ``--config`` JSON object (default: none)."""
    import furuta_jax.sim.evaluate
    import furuta_jax.maps
    import furuta_jax.reproduce
    from furuta_jax import tuning
    seen = {}
    monkeypatch.setattr(furuta_jax.reproduce, "reproduce", lambda out, opts, **kw: seen.update(config=opts.config()))
    monkeypatch.setattr(furuta_jax.sim.evaluate, "evaluate_cases",
                        lambda c, cases, config, **kw: seen.update(config=config) or [])
    monkeypatch.setattr(furuta_jax.maps, "run_map", lambda out, spec, **kw: seen.update(config=spec.sim_config()) or {
        "written": False, "stabilized_fraction": {}})
    monkeypatch.setattr(tuning, "tune", lambda cfg, out, **kw: seen.update(config=cfg.sim_config()))
    (tmp_path / "g.json").write_text(json.dumps(GAINS if gains is None else gains))
    (tmp_path / "c.json").write_text(json.dumps([{"ic": [0.1, 0, 0.1, 0]}]))
    argv = {"reproduce": ["reproduce", "--out", str(tmp_path / "r"), "--t-final", "1"],
            "evaluate": ["evaluate", "--gains", str(tmp_path / "g.json"), "--cases", str(tmp_path / "c.json"),
                         "--out", str(tmp_path / "e.json"), "--t-final", "1"],
            "map": ["map", "--out", str(tmp_path / "m"), "--grid", "2", "--t-final", "1"],
            "tune": ["tune", "--out", str(tmp_path / "t"), "--t-final", "1", "--chunk-steps", "100"]}[command]
    if command == "tune" and tune_settings is not None:
        (tmp_path / "tune.json").write_text(json.dumps(tune_settings))
        argv += ["--config", str(tmp_path / "tune.json")]
    assert main([*argv, "--no-progress", *flags]) == 0
    return seen["config"]
