"""Both families on chains made from Gymnasium environments, and on Highway: ``suite``, ``highway``.

``suite`` runs discrete-action two-level chains of `mf_gym.suite.SUITE` (`SUITE_BUDGETS`:
CartPole and Acrobot); ``highway`` runs ``mf_gym/Highway-v0``. On every chain: GPQ-MFRL and
GPQ (the GP Q learner at the top only) where the budget lets a GP learner run, Direct, Frozen
and Transferred around SB3's DQN and PPO, and AgentSwitching around DQN. (The continuous-action
chains need the greedy evaluation of :mod:`mf_agents.experiments.callbacks` to pass a
continuous action through; it casts the action to an ``int`` today. The rows are built for
them: PPO only, AgentSwitching PPO.)

Every row is measured as the ``reward`` experiment's rows are
(:mod:`mf_agents.experiments.model_free`): greedy episodes at the top level every few samples
(not counted), and the samples per level. These chains are episodic with a return to maximise
(CartPole's reward is 1 a step, whatever the policy), so the level a learner is timed to is a
*greedy return*: the real (top-level) samples and the total cost until the greedy return
reaches :data:`LEVEL_SHARE` of the best learner's final return and stays there; a run that
never does counts what it took (a lower bound), as
[`samples_to_target`][mf_agents.experiments.convergence.samples_to_target] counts it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mf_agents.experiments.plotting import on_grid, save, shaded, subplots, write_csv, write_summary
from mf_agents.experiments.tables import (
    Result,
    bootstrap_ratio,
    by_label,
    censored_note,
    chain_costs,
    fmt,
    markdown_table,
    mean_std,
    row_name,
)
from mf_agents.experiments.trials import Experiment, Trial

__all__ = ["EXPERIMENTS", "HIGHWAY_BUDGETS", "LEVEL_SHARE", "SUITE_BUDGETS", "ChainBudgets"]

HIGHWAY = "mf_gym/Highway-v0"

#: The return level every learner is timed to: this share of the best learner's final greedy
#: return (the mean over seeds), ``best - (1 - share) * |best|`` for a negative one.
LEVEL_SHARE = 0.9
#: Share of the cheapest reward scale a real sample costs an AgentSwitching agent (see
#: `_cost_penalty`): enough that the agent has a reason to learn below, small against a step's
#: reward so that the task still dominates.
COST_SHARE = 0.1


@dataclass(frozen=True)
class ChainBudgets:
    """The budgets of one chain's rows.

    Attributes:
        real: Real (top-level) samples of every single-level learner (Direct, and Frozen and
            Transferred after their simulator phase), and the cap on the real samples of
            GPQ-MFRL and AgentSwitching.
        sim: Simulator (lowest-level) samples of Frozen and Transferred.
        total: The budget over all levels of GPQ-MFRL and AgentSwitching.
        gp_real: Real samples of GPQ and the cap on GPQ-MFRL's (a GP Q learner refits every
            target at every sample: a few thousand samples is what it affords); 0: no GP rows.
        gp_total: GPQ-MFRL's budget over all levels.
        eval_every: Samples (all levels) between two greedy evaluations.
        eval_max_steps: Cap on an evaluation episode (``None``: the chain's own limit).
    """

    real: int
    sim: int
    total: int
    gp_real: int
    gp_total: int
    eval_every: int
    eval_max_steps: int | None = None


#: Budgets per chain of ``suite``, sized for a two-core machine shared with other jobs (PPO and
#: DQN about 400 samples a second there, a GP Q learner about 50 at a thousand samples): the
#: run in docs/chains-from-gymnasium.md took the wall-clock it gives. More chains of the suite
#: run by adding them here (``mf_gym/MountainCarMF-v0``, whose top no learner solves in a
#: budget this size; ``mf_gym/LunarLanderMF-v0`` with ``gp_real=0``: a GP Q function over its 8
#: dimensions needs more samples than it affords). CartPole: a chain without a gap; Acrobot: a
#: cheap level whose policy is useful at the top but wrong (docs/chains-from-gymnasium.md).
SUITE_BUDGETS: dict[str, ChainBudgets] = {
    "mf_gym/CartPoleMF-v0": ChainBudgets(2_000, 5_000, 6_000, 1_000, 3_000, 250),
    "mf_gym/AcrobotMF-v0": ChainBudgets(2_000, 5_000, 6_000, 1_000, 3_000, 250),
}
#: ``--smoke``: one chain, a few dozen samples.
_SMOKE_SUITE: dict[str, ChainBudgets] = {
    "mf_gym/CartPoleMF-v0": ChainBudgets(30, 40, 80, 20, 40, 30, 20),
}
#: Highway's budget: its full level (15 Hz simulation, 50 vehicles) takes 2–4 samples a second
#: on a busy two-core machine, its fast level about 20, and every greedy evaluation drives the
#: full level; 60 real samples (1.5 episodes of 40) per row is what a few minutes per run allow.
HIGHWAY_BUDGETS = ChainBudgets(60, 500, 300, 40, 200, 200, 15)
_SMOKE_HIGHWAY = ChainBudgets(8, 8, 16, 6, 12, 8, 4)
#: ``--smoke`` drives Highway with 5 other vehicles: the chain's cost is its traffic.
_SMOKE_HIGHWAY_KWARGS: dict[str, Any] = {"config": {"vehicles_count": 5}}

#: Display names of the inner learners.
_FAMILY = {"gpq": "GPQ", "dqn": "DQN", "ppo": "PPO"}


def _chain_label(env_id: str) -> str:
    return env_id.removeprefix("mf_gym/").removesuffix("-v0")


def _discrete(env_id: str) -> bool:
    import gymnasium as gym
    from gymnasium import spaces

    import mf_gym  # noqa: F401  (registers the chains)

    env = gym.make(env_id)
    try:
        return isinstance(env.action_space, spaces.Discrete)
    finally:
        env.close()


def _cost_penalty(env_id: str, probe: int = 200) -> float:
    """AgentSwitching's reward reduction per unit of cost, derived from the chain: a real
    sample costs :data:`COST_SHARE` of the chain's reward scale, the largest ``|reward|`` of a
    step by its declared ``reward_range``, else the mean ``|reward|`` a step of random actions
    earns at the lowest level (``probe`` seeded steps)."""
    import gymnasium as gym

    import mf_gym  # noqa: F401

    env = gym.make(env_id)
    chain: Any = env.unwrapped
    if chain.reward_range is not None:
        scale = max(abs(float(v)) for v in chain.reward_range)
    else:
        env.action_space.seed(0)
        env.reset(seed=0)
        rewards = []
        for _ in range(probe):
            _, r, term, trunc, _ = env.step(env.action_space.sample())
            rewards.append(abs(float(r)))
            if term or trunc:
                env.reset()
        scale = float(np.mean(rewards))
    env.close()
    return COST_SHARE * (scale or 1.0) / float(chain.costs[-1])


def _rows(env_id: str, b: ChainBudgets) -> list[tuple[str, str, int, dict[str, Any], int | None]]:
    """``(label, learner, steps, params, top_steps)`` of every row of one chain's table."""
    discrete = _discrete(env_id)
    rows: list[tuple[str, str, int, dict[str, Any], int | None]] = []
    if discrete and b.gp_real:
        rows.append(("GPQ-MFRL", "gpq-mfrl", b.gp_total, {}, b.gp_real))
        rows.append(("GPQ", "direct", b.gp_real, {"learner": "gpq"}, None))
    for family in ("dqn", "ppo") if discrete else ("ppo",):
        name = _FAMILY[family]
        rows.append((f"Direct {name}", "direct", b.real, {"learner": family}, None))
        for kind in ("frozen", "transferred"):
            sim: dict[str, Any] = {"learner": family, "sim_samples": b.sim}
            rows.append((f"{kind.title()} {name}", kind, b.real, sim, None))
    family = "dqn" if discrete else "ppo"
    # a switch costs as much reward as a real sample: without a price the agent learns to switch
    # back and forth (a switch takes no sample and ends no episode)
    penalty = _cost_penalty(env_id)
    agent: dict[str, Any] = {
        "learner": family,
        "cost_penalty": penalty,
        "switch_penalty": penalty * chain_costs(env_id)[-1],
    }
    rows.append((f"AgentSwitching {_FAMILY[family]}", "agent-switching", b.total, agent, b.real))
    return rows


def _trials(
    experiment: str,
    budgets: dict[str, ChainBudgets],
    seeds: Sequence[int],
    env_kwargs: dict[str, Any] | None = None,
) -> list[Trial]:
    trials = []
    for env_id, b in budgets.items():
        for label, learner, steps, params, top in _rows(env_id, b):
            for s in seeds:
                trials.append(
                    Trial(
                        experiment,
                        learner,
                        env_id,
                        steps,
                        s,
                        env_kwargs=dict(env_kwargs or {}),
                        params=params,
                        label=f"{_chain_label(env_id)}: {label}",
                        top_steps=top,
                        eval_every=b.eval_every,
                        eval_max_steps=b.eval_max_steps,
                    )
                )
    return trials


def _suite_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    return _trials("suite", _SMOKE_SUITE if smoke else SUITE_BUDGETS, seeds)


def _highway_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    if smoke:
        return _trials("highway", {HIGHWAY: _SMOKE_HIGHWAY}, seeds, _SMOKE_HIGHWAY_KWARGS)
    return _trials("highway", {HIGHWAY: HIGHWAY_BUDGETS}, seeds)


# ---------------------------------------------------------------------- analysis


def _final(r: Result) -> float:
    return float(r["curve"]["greedy_return"][-1])


def level_target(groups: dict[str, list[Result]], share: float = LEVEL_SHARE) -> tuple[float, str]:
    """The return level of a chain's table and the learner it comes from: ``share`` of the best
    learner's mean final greedy return (``best - (1 - share) * |best|``).

    Example:
        >>> run = lambda g: {"curve": {"greedy_return": [0.0, g]}}
        >>> level_target({"a": [run(100.0), run(80.0)], "b": [run(50.0)]})
        (81.0, 'a')
        >>> level_target({"a": [run(-100.0)]})
        (-110.0, 'a')
    """
    finals = {label: float(np.mean([_final(r) for r in rs])) for label, rs in groups.items()}
    if not finals:
        return float("nan"), ""
    best = max(finals, key=lambda k: finals[k])
    return finals[best] - (1.0 - share) * abs(finals[best]), best


def to_level(r: Result, target: float, costs: np.ndarray) -> tuple[float, float, bool]:
    """Real samples and total cost until the run's greedy return reaches ``target`` and stays
    there (from the evaluation at which it does), and whether it did; a run that never does
    counts everything it took (a lower bound).

    Example:
        >>> curve = {"top": [0, 10, 20], "greedy_return": [0.0, 9.0, 10.0],
        ...          "samples": [[0, 0], [100, 10], [100, 20]]}
        >>> to_level({"curve": curve}, 9.0, np.array([1.0, 10.0]))
        (10.0, 200.0, True)
    """
    top = np.asarray(r["curve"]["top"], dtype=np.float64)
    greedy = np.asarray(r["curve"]["greedy_return"], dtype=np.float64)
    samples = np.asarray(r["curve"]["samples"], dtype=np.float64).reshape(len(top), -1)
    below = np.flatnonzero(greedy < target)
    # the first evaluation from which it stays there (the last one when it ends below)
    i = 0 if below.size == 0 else int(below[-1]) + 1
    reached = i < len(top)
    i = min(i, len(top) - 1)
    n = float(top[i])
    return n, float(samples[i] @ costs), reached


def _chain_rows(
    groups: dict[str, list[Result]], costs: np.ndarray
) -> tuple[list[dict[str, str]], dict[str, list[tuple[float, float, bool]]], float, str]:
    target, best = level_target(groups)
    rows, reached = [], {}
    for label, rs in groups.items():
        to = [to_level(r, target, costs) for r in rs]
        reached[label] = to
        cens = [(n, ok) for n, _, ok in to]
        rows.append(
            {
                "learner": row_name(label),
                "seeds": str(len(rs)),
                "real samples": mean_std([r["samples_per_fidelity"][-1] for r in rs], 0),
                "simulator samples": mean_std(
                    [int(np.sum(r["samples_per_fidelity"][:-1])) for r in rs], 0
                ),
                "total cost": mean_std([float(r["samples_per_fidelity"] @ costs) for r in rs], 0),
                "final greedy return": mean_std([_final(r) for r in rs]),
                "real samples to the level": mean_std([n for n, _, _ in to], 0)
                + censored_note(cens),
                "cost to the level": mean_std([c for _, c, _ in to], 0),
                "wall-clock (s)": mean_std([r["wall_time"] for r in rs], 1),
            }
        )
    return rows, reached, target, best


def _ratio_rows(reached: dict[str, list[tuple[float, float, bool]]]) -> list[dict[str, str]]:
    """Every learner that uses the cheap level against the best Direct learner (the top only):
    the ratio of real samples and of total cost to the level, with 95% bootstrap CIs."""
    direct = [k for k in reached if row_name(k).startswith(("Direct", "GPQ"))]
    direct = [k for k in direct if row_name(k) != "GPQ-MFRL"]
    if not direct:
        return []

    def rank(k: str) -> tuple[int, float]:
        return (-sum(ok for *_, ok in reached[k]), float(np.mean([n for n, *_ in reached[k]])))

    best = min(direct, key=rank)
    den = reached[best]
    rows = []
    for k in reached:
        if k in direct:
            continue
        num = reached[k]
        paired = len(num) == len(den)
        n_ratio, n_low, n_high = bootstrap_ratio(
            [n for n, *_ in num], [n for n, *_ in den], paired=paired
        )
        c_ratio, c_low, c_high = bootstrap_ratio(
            [c for _, c, _ in num], [c for _, c, _ in den], paired=paired
        )
        missed = (sum(not ok for *_, ok in num), sum(not ok for *_, ok in den))
        bound = {(True, False): "≥ ", (False, True): "≤ ", (True, True): "unbounded: "}
        prefix = bound.get((missed[0] > 0, missed[1] > 0), "")
        rows.append(
            {
                "learner": row_name(k),
                "against": row_name(best) + " (the best top-only learner)",
                "ratio of real samples to the level": prefix + fmt(n_ratio, 2),
                "95% CI": f"[{fmt(n_low, 2)}, {fmt(n_high, 2)}]",
                "ratio of cost to the level": prefix + fmt(c_ratio, 2),
                "95% CI (cost)": f"[{fmt(c_low, 2)}, {fmt(c_high, 2)}]",
                "runs that never reached it (learner, baseline)": f"{missed[0]}, {missed[1]}",
            }
        )
    return rows


def _figure(
    groups: dict[str, list[Result]], costs: np.ndarray, target: float, out: Path, name: str
) -> list[dict[str, Any]]:
    """Greedy return at the top against real samples and against total cost."""
    import matplotlib.pyplot as plt

    fig, axes = subplots(2, width=4.2)
    colours = plt.get_cmap("tab10")(np.linspace(0, 1, max(len(groups), 2)))
    csv_rows: list[dict[str, Any]] = []
    for (label, rs), colour in zip(groups.items(), colours, strict=False):
        style: dict[str, Any] = {"color": colour}
        if row_name(label) == "GPQ-MFRL":
            style.update(color="k", lw=2.0)
        greedy = [np.asarray(r["curve"]["greedy_return"], dtype=np.float64) for r in rs]
        tops = [np.asarray(r["curve"]["top"], dtype=np.float64) for r in rs]
        cost = [
            np.asarray(r["curve"]["samples"], dtype=np.float64).reshape(len(t), -1) @ costs
            for r, t in zip(rs, tops, strict=True)
        ]
        for ax, xs in ((axes[0, 0], tops), (axes[0, 1], cost)):
            x, y = on_grid([np.maximum.accumulate(x) for x in xs], greedy)
            shaded(ax, x, y, row_name(label), **style)
        for r, t, c, g in zip(rs, tops, cost, greedy, strict=True):
            csv_rows += [
                {
                    "chain": r["trial"]["env_id"],
                    "learner": row_name(label),
                    "seed": r["trial"]["seed"],
                    "real_samples": int(t[i]),
                    "total_cost": float(c[i]),
                    "greedy_return": float(g[i]),
                }
                for i in range(len(t))
            ]
    for ax in axes[0]:
        if np.isfinite(target):
            ax.axhline(target, color="k", lw=0.8, ls=":", label="the level")
        ax.set_ylabel("greedy return at the top")
    axes[0, 0].set_xlabel("real (top-level) samples")
    axes[0, 1].set_xlabel("total cost (samples × cost per level)")
    axes[0, 1].set_xscale("symlog", linthresh=100.0)
    axes[0, 1].set_xlim(left=0.0)
    axes[0, 0].legend(fontsize=5, ncol=2)
    fig.suptitle(f"{name}: both families, greedy return at the top")
    save(fig, out / f"{name.lower()}.png")
    return csv_rows


def _analyse(results: Sequence[Result], out: Path, title: str) -> list[str]:
    by_chain: dict[str, list[Result]] = {}
    for r in results:
        by_chain.setdefault(r["trial"]["env_id"], []).append(r)
    all_rows: list[dict[str, str]] = []
    summary: list[dict[str, str]] = []
    notes: list[str] = []
    figures, csv_rows, ratio_csv = [], [], []
    for env_id, rs in by_chain.items():
        chain = _chain_label(env_id)
        costs = chain_costs(env_id)
        groups = by_label(rs)
        rows, reached, target, best = _chain_rows(groups, costs)
        csv_rows += _figure(groups, costs, target, out, chain)
        figures.append(f"{chain.lower()}.png")
        ratios = _ratio_rows(reached)
        ratio_csv += [{"chain": chain, **row} for row in ratios]
        all_rows += [{"chain": chain, **row} for row in rows]
        fewest = min(
            reached,
            key=lambda k: (-sum(ok for *_, ok in reached[k]), np.mean([n for n, *_ in reached[k]])),
        )
        cheapest = min(
            reached,
            key=lambda k: (
                -sum(ok for *_, ok in reached[k]),
                np.mean([c for _, c, _ in reached[k]]),
            ),
        )
        mf = next((r for r in ratios if r["learner"] == "GPQ-MFRL"), None)
        summary.append(
            {
                "chain": chain,
                "level (greedy return)": fmt(target, 1),
                "best final return": row_name(best),
                "fewest real samples to the level": row_name(fewest),
                "cheapest to the level": row_name(cheapest),
                "GPQ-MFRL / best top-only, real samples": mf["ratio of real samples to the level"]
                if mf
                else "n/a",
            }
        )
        notes += [
            f"## {chain}",
            f"Level: greedy return {fmt(target, 1)} = {LEVEL_SHARE:.0%} of the best mean final "
            f"return ({row_name(best)}); costs per level {costs.tolist()}.",
            markdown_table(ratios),
        ]
    write_csv(out / "curves.csv", csv_rows)
    write_csv(out / "ratios.csv", ratio_csv)
    write_csv(out / "chains.csv", summary)
    notes = [
        "Across chains: the learner that reaches the level with the fewest real samples and at "
        "the lowest total cost (ties broken by the runs that reach it).",
        markdown_table(summary),
        *notes,
        "Every row runs on the same seeds. Frozen and Transferred learn first at the lowest "
        "level (simulator samples); AgentSwitching chooses its level itself, paying "
        f"{COST_SHARE:.0%} of the chain's reward scale (its largest |reward| a step, or the mean "
        "|reward| of random actions where it declares no range) per real sample "
        "(proportionally less below), and as much per switch. A run that never reaches the "
        "level counts all its real samples and cost (a lower bound). Ratios below 1 are "
        "savings; the confidence intervals are percentile bootstraps over seeds (10 000 "
        "replicates, paired).",
    ]
    return write_summary(
        out, title, all_rows, notes, figures, ["curves.csv", "ratios.csv", "chains.csv"]
    )


def _suite_analyse(results: Sequence[Result], out: Path) -> list[str]:
    return _analyse(results, out, "suite: both families on chains made from Gymnasium environments")


def _highway_analyse(results: Sequence[Result], out: Path) -> list[str]:
    return _analyse(results, out, "highway: both families on the Highway chain")


#: The experiments of this module, in ``mfrl list`` order.
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "suite",
        "both families on suite chains (CartPoleMF, AcrobotMF): real samples and total cost to "
        "a greedy-return level",
        _suite_trials,
        _suite_analyse,
        5,
    ),
    Experiment(
        "highway",
        "both families on mf_gym/Highway-v0: greedy return against real samples and cost",
        _highway_trials,
        _highway_analyse,
        5,
    ),
)
