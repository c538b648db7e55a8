"""Experiment: a tuned gains file against the paper's gains on a further held-out set, through ``furuta-jax evaluate``.

    .venv/bin/python -m experiments.heldout_seed experiments/results/tune_global_umax2_tuned.json --seed 2

Draws the file's held-out distribution again with another seed (as many random and hard cases as its
run held out, the same case tables, disjoint from its training set), writes them to a CASES.json,
runs ``furuta-jax evaluate --gains FILE`` on them as the file is (no ``--dt``: the command picks the
step the gains need) and ``furuta-jax evaluate`` with the paper's gains, both at the run's torque
limit and horizon, and writes ``<file stem>_seed<N>.json`` beside the file (the two commands, the
cases stabilized, those lost and gained, the mean ITSE(phi1) + ITSE(phi2) over the common ones and
its ratio, the largest |u|).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np


def draw_cases(config: dict, seed: int) -> list:
    """The held-out cases of a tuned file's ``config`` drawn again with ``seed`` (those of its training set left out)."""
    from furuta_jax.tuning.config import TuneConfig

    cfg = TuneConfig.from_stored({k: v for k, v in config.items() if k != "command"}, where="config")
    train, _ = cfg.case_sets()
    fresh = TuneConfig.from_stored({**{k: v for k, v in config.items() if k != "command"}, "heldout_seed": seed}, where="config")
    _, heldout = fresh.case_sets()
    seen = {json.dumps(c, sort_keys=True) for c in train}
    return [c for c in heldout if json.dumps(c, sort_keys=True) not in seen]


def _evaluate(args: list, out: Path) -> list:
    command = [sys.executable, "-c", "import sys; from furuta_jax.cli import main; sys.exit(main())"]  # furuta-jax
    subprocess.run([*command, "evaluate", *args, "--out", str(out), "--no-progress"], check=True, stdout=subprocess.DEVNULL)
    return json.loads(out.read_text())["results"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.heldout_seed", description=__doc__.splitlines()[0])
    p.add_argument("gains", help="a tuned.json")
    p.add_argument("--seed", type=int, default=2, help="held-out seed (default 2; the run's own is 1)")
    p.add_argument("--work", default="out/heldout_seed", help="folder for the cases and the evaluate outputs")
    args = p.parse_args(argv)
    gains = Path(args.gains)
    config = json.loads(gains.read_text())["config"]
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    cases = work / f"cases_seed{args.seed}.json"
    cases.write_text(json.dumps(draw_cases(config, args.seed)))
    common = ["--cases", str(cases), "--t-final", f"{config['t_final']:g}"]
    if config.get("u_max") is not None:
        common += ["--u-max", f"{config['u_max']:g}"]
    runs = {"tuned": ["--gains", str(gains), *common], "paper": common}
    results = {name: _evaluate(a, work / f"{name}_seed{args.seed}.json") for name, a in runs.items()}
    ok = {k: np.array([r["status"] == "stabilized" for r in v]) for k, v in results.items()}
    both = ok["tuned"] & ok["paper"]
    itse = {k: float(np.mean([r["phi1"]["ITSE"] + r["phi2"]["ITSE"] for r, b in zip(v, both) if b])) for k, v in results.items()}
    record = {"gains": str(gains), "seed": args.seed, "cases": len(ok["paper"]),
              "commands": {k: "furuta-jax evaluate " + " ".join(a) + " --out OUT.json" for k, a in runs.items()},
              "stabilized": {k: int(v.sum()) for k, v in ok.items()},
              "lost": [int(i) for i in np.flatnonzero(ok["paper"] & ~ok["tuned"])],
              "gained": [int(i) for i in np.flatnonzero(ok["tuned"] & ~ok["paper"])],
              "common": int(both.sum()), "mean_itse_phi1_plus_phi2": itse,
              "ratio": itse["tuned"] / itse["paper"],
              "max_abs_u": {k: float(max(r["max_abs_u"] for r in v)) for k, v in results.items()},
              "dt": {k: json.loads((work / f"{k}_seed{args.seed}.json").read_text())["config"]["dt"] for k in runs}}
    out = gains.with_name(gains.name.replace("_tuned.json", f"_seed{args.seed}.json"))
    from furuta_jax.output.io import write_json

    write_json(out, record)
    print(f"{out}: ratio {record['ratio']:.4f} over {record['common']} common of {record['cases']}, lost {record['lost'] or 'none'}, "
          f"max |u| {record['max_abs_u']['tuned']:g} N m", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
