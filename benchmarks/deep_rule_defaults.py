"""Where MF-DQN's plateau-rule defaults are checked: the random chains' tuning set (issue 26's
protocol: generator seeds 0, 1, …; never the held-out bases), not the solve benchmark's tasks.

Each MF-DQN variant (one option of `mf_agents.deep.PlateauSwitching` changed from its default)
and Direct DQN run on the first ``--chains`` chains of ``random-chains-tune`` with that
experiment's budgets (1500 real samples, 4000 in all for MF-DQN) until the greedy policy at the
top is near-optimal (`mf_gym.envs.random.reference`). The table gives, per learner, how many
chains it got there on and the median of its real samples on the chains where every learner
did. It measures; it asserts nothing.

    nice -n 15 python benchmarks/deep_rule_defaults.py --chains 6 --out results/deep_rule_defaults
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from mfrl_bench.backends import run_trials
from mfrl_bench.random_chains import _outcome, _reference, chain_trials

#: label -> MF-DQN options that differ from the defaults
VARIANTS: dict[str, dict[str, Any]] = {
    "MF-DQN": {},
    "MF-DQN cheap_share=0.25": {"cheap_share": 0.25},
    "MF-DQN cheap_share=0.75": {"cheap_share": 0.75},
    "MF-DQN no down": {"down_fraction": 1.0},
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--chains", type=int, default=6)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--out", default="results/deep_rule_defaults")
    args = p.parse_args()
    base = chain_trials("random-chains-tune", 0, args.chains, False, ["MF-DQN", "Direct DQN"])
    trials = []
    for t in base:
        if t.label == "Direct DQN":
            trials.append(t)
            continue
        for label, params in VARIANTS.items():
            trials.append(dataclasses.replace(t, label=label, params={**t.params, **params}))
    results = run_trials(trials, Path(args.out), jobs=args.jobs)
    outcomes: dict[str, dict[tuple[str, int], tuple[bool, int]]] = {}
    refs: dict[tuple[str, int], float] = {}
    for r in results:
        trial = r["trial"]
        key = (trial["env_id"], int(trial["env_kwargs"]["seed"]))
        if key not in refs:
            refs[key] = float(_reference(trial).near_optimal)
        outcomes.setdefault(trial["label"], {})[key] = _outcome(r, refs[key])
    everyone = [k for k in refs if all(o.get(k, (False, 0))[0] for o in outcomes.values())]
    print(f"| learner | near-optimal | median real samples where all got there ({len(everyone)}) |")
    print("|---|---|---|")
    for label, o in outcomes.items():
        got = sum(ok for ok, _ in o.values())
        med = np.median([o[k][1] for k in everyone]) if everyone else float("nan")
        print(f"| {label} | {got} / {len(o)} | {med:.0f} |")
    print("\nPer chain: real samples to near-optimal (>= n: not reached in n)\n")
    print("| chain | " + " | ".join(outcomes) + " |")
    print("|---" * (len(outcomes) + 1) + "|")
    for key in refs:
        cells = [f"{n}" if ok else f">={n}" for ok, n in (o[key] for o in outcomes.values())]
        print(f"| {key[0].split('/')[1]} seed {key[1]} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
