"""``random-chains``: do the defaults travel? Each learner pair on chains nobody looked at.

Chains come from `mf_gym.random_chain` (RandomNav and RandomControl, 2 and 3 levels, reward
range declared or not, in turn: chain ``i`` is family ``i mod 2``, ``2 + (i // 2) mod 2``
levels, range declared when ``(i // 4)`` is even). Two sets of generator seeds:

* ``random-chains-tune``: seeds ``0, 1, 2, …``, the chains defaults may be chosen on;
* ``random-chains``: seeds ``HELDOUT_BASE + i``, held out: drawn once at random and not looked
  at while a default was chosen. A change of default is kept only if these numbers say so.

On every chain each learner runs with its defaults (and the paper's variants beside them) until
its greedy policy at the top reaches the chain's near-optimal return (`mf_gym.envs.random.
reference`: 10 % of the way from the reference return down to chance), or until ``TOP_BUDGET``
real (top-level) samples. Per pair — the multi-fidelity learner against its single-level
version — the summary gives the share of chains where the multi-fidelity learner gets there
with fewer real samples, the median ratio of real samples with a bootstrap CI over chains, and
the share where it fails while the single-level learner succeeds.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mfrl_bench import plotting
from mfrl_bench.grid import Row, trial_grid
from mfrl_bench.settings import hyperparams
from mfrl_bench.spec import STOP_EXTRA, Experiment, Result, Trial

__all__ = [
    "DEEP_PAIRS",
    "HELDOUT_BASE",
    "PAIRS",
    "TOP_BUDGET",
    "TOTAL_BUDGET",
    "chain_of",
    "chain_trials",
    "pair_rows",
]

#: First generator seed of the held-out chains: drawn with ``numpy.random.SeedSequence()``
#: on 2026-12-22, after RandomControl was redrawn to need swinging, before any chain of this
#: set was run. (The first held-out set, seeds 360 226 onwards, has been looked at since.)
HELDOUT_BASE = 123_660
#: Smoke runs draw their chains this far above the set's seeds.
SMOKE_OFFSET = 10_000_000
#: Real (top-level) samples a learner may take on one chain.
TOP_BUDGET = 1500
#: Samples over all levels a multi-fidelity learner may take.
TOTAL_BUDGET = 4000
#: Samples between two checks of the greedy policy (only after new top-level samples).
EVAL_EVERY = 25
#: Greedy episodes per check.
EVAL_EPISODES = 3

#: The learners by label: (command-line learner, parameters), in the tables' order
#: (``hyperparams/random_chains.yml``, whose comments say what each row is for).
LEARNERS: dict[str, tuple[str, dict[str, Any]]] = {
    label: (row["learner"], row["params"]) for label, row in hyperparams("random_chains").items()
}

#: (multi-fidelity label, single-level label) per comparison.
PAIRS: tuple[tuple[str, str], ...] = (
    ("GP-VI-MFRL", "GP-VI"),
    ("GP-VI-MFRL (fitted, self-correcting)", "GP-VI (fitted, self-correcting)"),
    ("GP-VI-MFRL (cross-fidelity)", "GP-VI"),
    ("GPQ-MFRL", "GPQ"),
    ("GPQ-MFRL (settled)", "GPQ"),
    ("GPQ-MFRL (paper)", "GPQ"),
    ("GPQ-MFRL (cross-fidelity)", "GPQ"),
)
#: The deep pair, run on request (``chain_trials(labels=...)``): at these budgets neither
#: learner usually gets there, so it is kept out of the default trial list.
DEEP_PAIRS: tuple[tuple[str, str], ...] = (("MF-DQN", "Direct DQN"),)

#: Per learner label and chain ``(env_id, seed)``: (got there, real samples).
Outcomes = dict[str, dict[tuple[str, int], tuple[bool, int]]]

_IDS = {"nav": "mf_gym/RandomNav-v0", "control": "mf_gym/RandomControl-v0"}


def chain_of(index: int, base: int) -> tuple[str, dict[str, Any]]:
    """The ``index``-th chain of a set starting at seed ``base``: ``(env_id, env_kwargs)``."""
    family = ("nav", "control")[index % 2]
    kwargs = {
        "seed": int(base + index),
        "n_levels": 2 + (index // 2) % 2,
        "declare_range": (index // 4) % 2 == 0,
    }
    return _IDS[family], kwargs


def chain_trials(
    experiment: str,
    base: int,
    n_chains: int,
    smoke: bool,
    labels: Sequence[str] | None = None,
) -> list[Trial]:
    """Every learner of ``labels`` (default those of `PAIRS`) on chains ``0 … n_chains-1`` of
    a set (``labels`` name entries of `LEARNERS`)."""
    top, total = (40, 80) if smoke else (TOP_BUDGET, TOTAL_BUDGET)
    if smoke:  # chains of neither set: a smoke run looks at no chain of the protocol
        base += SMOKE_OFFSET
    if labels is None:  # the learners of the pairs, in order
        labels = list(dict.fromkeys(label for pair in PAIRS for label in pair))
    evaluation = {
        "top_steps": top,
        "eval_every": 10 if smoke else EVAL_EVERY,
        "eval_episodes": 1 if smoke else EVAL_EPISODES,
        "extras": (STOP_EXTRA,),
    }
    rows = []
    for i in range(n_chains):
        env_id, kwargs = chain_of(i, base)
        for label in labels:
            learner, params = LEARNERS[label]
            multi = learner.endswith("-mfrl") or learner.startswith("mf-")
            steps = total if multi else top
            settings = {"env_kwargs": kwargs, **evaluation}
            rows.append(Row(learner, env_id, steps, label, params, settings))
    # one seed: the chain (seeded by its index) is what varies
    return trial_grid(experiment, rows, [0])


def _outcome(result: Result, near_optimal: float) -> tuple[bool, int]:
    """Whether the run's greedy return reached ``near_optimal``, and its real samples until
    then (all it took when it did not: a lower bound)."""
    curve = result["curve"]
    top = np.asarray(curve["top"], dtype=np.int64)
    returns = np.asarray(curve["greedy_return"], dtype=np.float64)
    hit = np.flatnonzero(returns >= near_optimal)
    if len(hit):
        return True, int(top[hit[0]])
    return False, int(result["samples_per_fidelity"][-1])


def _reference(trial: dict[str, Any]) -> Any:
    """The trial's chain's `mf_gym.envs.random.Reference`."""
    import gymnasium as gym

    import mf_gym  # noqa: F401  (registers the chains)

    env = gym.make(trial["env_id"], **trial["env_kwargs"])
    return env.unwrapped.reference()  # type: ignore[attr-defined]


def _ratios(
    outcomes: Outcomes, mf: str, single: str, keys: Sequence[tuple[str, int]]
) -> list[tuple[tuple[str, int], float, bool]]:
    """Per chain of ``keys`` where at least one of the two got there: the chain, the ratio of
    real samples (at least 1 each) and whether the multi-fidelity learner got there."""
    out = []
    for k in keys:
        (ok_m, n_m), (ok_s, n_s) = outcomes[mf][k], outcomes[single][k]
        if ok_m or ok_s:
            out.append((k, max(n_m, 1) / max(n_s, 1), ok_m))
    return out


def _chain_key(trial: dict[str, Any]) -> tuple[str, int]:
    return trial["env_id"], int(trial["env_kwargs"]["seed"])


def _median_ci(values: Sequence[float], n_boot: int = 5000, seed: int = 0) -> tuple[float, ...]:
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return (float("nan"),) * 3
    rng = np.random.default_rng(seed)
    meds = np.median(v[rng.integers(v.size, size=(n_boot, v.size))], axis=1)
    low, high = np.percentile(meds, [2.5, 97.5])
    return float(np.median(v)), float(low), float(high)


def pair_rows(
    outcomes: Outcomes,
    pairs: Sequence[tuple[str, str]] = PAIRS,
    subset: Any = None,
) -> list[dict[str, str]]:
    """The summary's rows: per pair, over the chains both learners ran on (``subset(key)``
    picks some).

    A chain counts as *fewer* when the multi-fidelity learner reaches near-optimal and the
    single-level one does not, or does with more real samples. The ratio is the multi-fidelity
    learner's real samples over the single-level one's (at least 1 each), a run that never got
    there counting all it took; chains where neither got there have no ratio.
    """
    rows = []
    for mf, single in pairs:
        if mf not in outcomes or single not in outcomes:
            continue
        keys = sorted(set(outcomes[mf]) & set(outcomes[single]))
        if subset is not None:
            keys = [k for k in keys if subset(k)]
        if not keys:
            continue
        fewer = fails = 0
        for k in keys:
            (ok_m, n_m), (ok_s, n_s) = outcomes[mf][k], outcomes[single][k]
            fewer += ok_m and (not ok_s or n_m < n_s)
            fails += (not ok_m) and ok_s
        ratios = [ratio for _, ratio, _ in _ratios(outcomes, mf, single, keys)]
        med, low, high = _median_ci(ratios)
        n = len(keys)
        both_fail = n - len(ratios)
        rows.append(
            {
                "pair": f"{mf} / {single}",
                "chains": str(n),
                "fewer real samples": f"{100.0 * fewer / n:.0f} %",
                "fails where single succeeds": f"{100.0 * fails / n:.0f} %",
                "median ratio [95 % CI]": f"{med:.2f} [{low:.2f}, {high:.2f}]",
                "reached (MF / single)": (
                    f"{sum(outcomes[mf][k][0] for k in keys)} / "
                    f"{sum(outcomes[single][k][0] for k in keys)}"
                ),
                "neither": str(both_fail),
            }
        )
    return rows


def _analyse(results: Sequence[Result], out: Path, name: str) -> list[str]:
    outcomes: Outcomes = {}
    per_chain: dict[tuple[str, int], dict[str, Any]] = {}
    references: dict[tuple[str, int], Any] = {}
    for r in results:
        t = r["trial"]
        label = t["label"] or t["learner"]
        key = _chain_key(t)
        if key not in references:  # once per chain, not per learner
            references[key] = _reference(t)
            per_chain[key] = {
                "family": "nav" if "Nav" in t["env_id"] else "control",
                "chain_seed": key[1],
                "levels": t["env_kwargs"]["n_levels"],
                "range_declared": t["env_kwargs"]["declare_range"],
                "constant_action_near_optimal": bool(references[key].trivial),
            }
        ok, n = _outcome(r, float(references[key].near_optimal))
        outcomes.setdefault(label, {})[key] = (ok, n)
        row = per_chain[key]
        row[f"{label}: real samples"] = n if ok else f">={n}"
        row[f"{label}: samples per level"] = "/".join(str(x) for x in r["samples_per_fidelity"])
    plotting.write_csv(out / f"{name}_chains.csv", per_chain.values())
    rows = pair_rows(outcomes, PAIRS + DEEP_PAIRS)
    for title, pick in (
        ("nav", lambda k: "Nav" in k[0]),
        ("control", lambda k: "Control" in k[0]),
        ("2 levels", lambda k: per_chain[k]["levels"] == 2),
        ("3 levels", lambda k: per_chain[k]["levels"] == 3),
        ("range declared", lambda k: per_chain[k]["range_declared"]),
        ("range not declared", lambda k: not per_chain[k]["range_declared"]),
    ):
        for row in pair_rows(outcomes, PAIRS[:1] + PAIRS[3:4], subset=pick):
            rows.append({**row, "pair": f"{row['pair']} ({title})"})
    hard = lambda k: not per_chain[k]["constant_action_near_optimal"]  # noqa: E731
    for row in pair_rows(outcomes, PAIRS[:1] + PAIRS[3:4] + DEEP_PAIRS, subset=hard):
        rows.append({**row, "pair": f"{row['pair']} (no constant action near-optimal)"})
    figure = _plot(outcomes, out, name)
    notes = [
        "Near-optimal: the greedy return at the top reaches the reference return (value "
        "iteration on the top's true dynamics) less 10 % of its distance to the return of an "
        "episode that never arrives. "
        f"Budgets: {TOP_BUDGET} real samples, {TOTAL_BUDGET} in all for the multi-fidelity "
        "learners. A ratio is the multi-fidelity learner's real samples over the single-level "
        "one's; a run that never got there counts what it took (a bound); chains where "
        "neither got there have none.",
    ]
    return plotting.write_summary(
        out,
        f"{name.replace('_', '-')}: defaults on generated chains",
        rows,
        notes,
        [figure],
        [f"{name}_chains.csv"],
    )


def _plot(outcomes: Outcomes, out: Path, name: str) -> str:
    pairs = [p for p in PAIRS + DEEP_PAIRS if p[0] in outcomes and p[1] in outcomes]
    fig, axes = plotting.subplots(width=7.0, height=1.0 + 0.55 * max(len(pairs), 1))
    ax = axes[0, 0]
    for y, (mf, single) in enumerate(pairs):
        keys = sorted(set(outcomes[mf]) & set(outcomes[single]))
        per_chain = _ratios(outcomes, mf, single, keys)
        for k, ratio, ok_m in per_chain:
            colour = "tab:green" if ok_m else "tab:red"
            ax.scatter(ratio, y + np.random.default_rng(k[1]).uniform(-0.2, 0.2), s=12, c=colour)
        if per_chain:
            med, low, high = _median_ci([ratio for _, ratio, _ in per_chain])
            ax.plot([low, high], [y, y], c="black", lw=2)
            ax.scatter([med], [y], marker="|", s=200, c="black")
    ax.axvline(1.0, c="grey", ls="--", lw=1)
    ax.set_xscale("log")
    ax.set_yticks(range(len(pairs)), [f"{m} / {s}" for m, s in pairs])
    ax.set_xlabel("real samples to near-optimal: MF / single-level, per chain")
    ax.set_title("green: MF got there, red: not; bar: median, 95 % CI", fontsize=8)
    plotting.save(fig, out / f"{name}.png")
    return f"{name}.png"


def _heldout_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    return chain_trials("random-chains", HELDOUT_BASE, 2 if smoke else len(seeds), smoke)


def _tune_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    return chain_trials("random-chains-tune", 0, 2 if smoke else len(seeds), smoke)


EXPERIMENTS = (
    Experiment(
        "random-chains",
        "defaults on held-out generated chains: each MF learner against its single-level "
        "version (--seeds: number of chains)",
        _heldout_trials,
        lambda results, out: _analyse(results, out, "random_chains"),
        32,
    ),
    Experiment(
        "random-chains-tune",
        "the same on the tuning chains (seeds 0, 1, ...), where defaults may be chosen",
        _tune_trials,
        lambda results, out: _analyse(results, out, "random_chains_tune"),
        32,
    ),
)
