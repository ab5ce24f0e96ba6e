"""Both families on chains made from Gymnasium environments, and on Highway: ``suite``, ``highway``.

``suite`` runs every chain of `mf_gym.suite.SUITE`, two and three levels
(`SUITE_BUDGETS`); ``highway`` runs ``mf_gym/Highway-v0``. On every chain:

* the GP learners where they apply: GPQ-MFRL and GPQ (the GP Q learner at the top only) on the
  discrete-action chains whose budget lets a GP Q learner run; GP-VI-MFRL and GP-VI on the chains
  that supply a planner grid (MountainCar: `mf_gym.suite.mountain_car_planner` says why the
  others do not);
* Direct, Frozen and Transferred around the fitting SB3 algorithm (DQN and PPO for discrete
  actions, SAC for ``Box`` actions), and AgentSwitching around DQN or SAC;
* on the suite, MF-DQN or MF-SAC, the project's multi-fidelity deep learners, with the DQN and
  SAC settings of the ``deep`` experiment (`mfrl_bench.deep.DQN_SETTINGS`,
  ``SAC_SETTINGS``), which the suite's DQN and SAC rows share.

Every row is measured as the ``reward`` experiment's rows are
(:mod:`mfrl_bench.model_free`): greedy episodes at the top level every few samples
(not counted), and the samples per level. These chains are episodic with a return to maximise,
so the level a learner is timed to is a *greedy return*: :data:`LEVEL_SHARE` of the way from
the runs' first greedy return (the mean over every run of the chain, before learning) to the
best learner's final one, as the ``deep`` experiment times its rows. The table gives the real
(top-level) samples and the total cost until a run's greedy return reaches that level and
stays there; a run that never does counts what it took (a lower bound), as
[`samples_to_target`][mfrl_bench.convergence.samples_to_target] counts it. A chain on
which no learner ends above the start has no level (the table says so).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mfrl_bench.deep import DQN_SETTINGS, SAC_SETTINGS
from mfrl_bench.grid import chain_rows, trial_grid
from mfrl_bench.plotting import on_grid, save, shaded, subplots, write_csv, write_summary
from mfrl_bench.settings import budgets
from mfrl_bench.spec import Experiment, Trial
from mfrl_bench.tables import (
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
            AgentSwitching and MF-DQN / MF-SAC.
        sim: Simulator (lowest-level) samples of Frozen and Transferred.
        total: The budget over all levels of AgentSwitching and MF-DQN / MF-SAC.
        gp_real: Real samples of GPQ and the cap on GPQ-MFRL's (a GP Q learner refits every
            target at every sample: a few thousand samples is what it affords); 0: no GPQ rows.
        gp_total: GPQ-MFRL's budget over all levels.
        eval_every: Samples (all levels) between two greedy evaluations.
        eval_max_steps: Cap on an evaluation episode (``None``: the chain's own limit).
        gpvi_real: Real samples of GP-VI and the cap on GP-VI-MFRL's (0: no GP-VI rows; they
            need the chain's planner grid).
        gpvi_total: GP-VI-MFRL's budget over all levels.
        gpvi_gamma: The GP-VI learners' discount (their default 0.95 values a state 20 steps
            ahead; MountainCar's goal is 100 and more steps away).
        families: The SB3 algorithms of Direct / Frozen / Transferred; AgentSwitching wraps
            the first (``"dqn"``, ``"ppo"``, ``"sac"``).
        deep: The ``deep`` experiment's DQN and SAC settings for the DQN / SAC rows, and an
            MF-DQN or MF-SAC row (``False``: the registry's SB3 defaults, no such row: Highway
            as it was run).
        seeds: At most this many seeds on this chain (the dear ones run fewer).
    """

    real: int
    sim: int
    total: int
    gp_real: int
    gp_total: int
    eval_every: int
    eval_max_steps: int | None = None
    gpvi_real: int = 0
    gpvi_total: int = 0
    gpvi_gamma: float = 0.95
    families: tuple[str, ...] = ("dqn", "ppo")
    deep: bool = True
    seeds: int = 5


#: Budgets per chain of ``suite``, sized for a two-core machine shared with four other jobs
#: (``hyperparams/suite_budgets.yml`` gives the measured rates and why each chain has its rows);
#: docs/chains-from-gymnasium.md gives the run's wall-clock.
SUITE_BUDGETS: dict[str, ChainBudgets] = budgets("suite_budgets", "full", ChainBudgets)
#: ``--smoke``: one discrete and one Box-action chain, a few dozen samples.
_SMOKE_SUITE: dict[str, ChainBudgets] = budgets("suite_budgets", "smoke", ChainBudgets)
#: Highway's budget: every greedy evaluation drives its full level (2–4 samples a second on a
#: busy two-core machine), so 60 real samples (1.5 episodes of 40) per row.
HIGHWAY_BUDGETS = budgets("suite_budgets", "highway", ChainBudgets)["mf_gym/Highway-v0"]
_SMOKE_HIGHWAY = budgets("suite_budgets", "highway_smoke", ChainBudgets)["mf_gym/Highway-v0"]
#: ``--smoke`` drives Highway with 5 other vehicles: the chain's cost is its traffic.
_SMOKE_HIGHWAY_KWARGS: dict[str, Any] = {"config": {"vehicles_count": 5}}

#: Display names and registry names of the inner learners.
_FAMILY = {"gpq": "GPQ", "dqn": "DQN", "ppo": "PPO", "sac": "SAC"}
_INNER = {"dqn": "dqn", "ppo": "ppo", "sac": "sb3-sac"}
#: The multi-fidelity learners of the tables (the others use one level, or a fixed schedule).
_MULTI_FIDELITY = ("GPQ-MFRL", "GP-VI-MFRL", "MF-DQN", "MF-SAC")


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


def _has_grid(env_id: str) -> bool:
    """Whether the chain supplies what the model-based learners plan with."""
    import gymnasium as gym

    import mf_gym  # noqa: F401

    env = gym.make(env_id)
    try:
        chain: Any = env.unwrapped
        return all(
            getattr(chain, k, None) is not None for k in ("grid", "reward_fn", "terminal_fn")
        )
    finally:
        env.close()


def _settings(family: str, b: ChainBudgets) -> dict[str, Any]:
    """The SB3 settings of ``family``'s rows (over the registry's defaults)."""
    if not b.deep:
        return {}
    return {"dqn": dict(DQN_SETTINGS), "sac": dict(SAC_SETTINGS)}.get(family, {})


def _rows(env_id: str, b: ChainBudgets) -> list[tuple[str, str, int, dict[str, Any], int | None]]:
    """``(label, learner, steps, params, top_steps)`` of every row of one chain's table."""
    discrete = _discrete(env_id)
    families = b.families
    if discrete == ("sac" in families):
        kind = "discrete" if discrete else "Box"
        raise ValueError(f"{env_id} has {kind} actions; its families {families} do not fit")
    rows: list[tuple[str, str, int, dict[str, Any], int | None]] = []
    if discrete and b.gp_real:
        rows.append(("GPQ-MFRL", "gpq-mfrl", b.gp_total, {}, b.gp_real))
        rows.append(("GPQ", "direct", b.gp_real, {"learner": "gpq"}, None))
    if discrete and b.gpvi_real and _has_grid(env_id):
        gamma = {"gamma": b.gpvi_gamma}
        rows.append(("GP-VI-MFRL", "gpvi-mfrl", b.gpvi_total, gamma, b.gpvi_real))
        rows.append(("GP-VI", "gpvi", b.gpvi_real, gamma, None))
    for family in families:
        name = _FAMILY[family]
        base = {"learner": _INNER[family], **_settings(family, b)}
        rows.append((f"Direct {name}", "direct", b.real, base, None))
        for kind in ("frozen", "transferred"):
            rows.append(
                (f"{kind.title()} {name}", kind, b.real, {**base, "sim_samples": b.sim}, None)
            )
    family = families[0]
    # a switch costs as much reward as a real sample: without a price the agent learns to switch
    # back and forth (a switch takes no sample and ends no episode)
    penalty = _cost_penalty(env_id)
    agent: dict[str, Any] = {
        "learner": _INNER[family],
        **_settings(family, b),
        "cost_penalty": penalty,
        "switch_penalty": penalty * chain_costs(env_id)[-1],
    }
    rows.append((f"AgentSwitching {_FAMILY[family]}", "agent-switching", b.total, agent, b.real))
    if b.deep:
        # MF-DQN / MF-SAC, with the settings of the DQN / SAC rows (net_arch their own way), and
        # the same algorithm at the top alone where the chain's families do not hold it
        deep = "dqn" if discrete else "sac"
        settings = _settings(deep, b)
        if deep not in families:
            name = _FAMILY[deep]
            rows.append(
                (f"Direct {name}", "direct", b.real, {"learner": _INNER[deep], **settings}, None)
            )
        mf = {k: v for k, v in settings.items() if k != "policy_kwargs"}
        mf["net_arch"] = list(settings["policy_kwargs"]["net_arch"])
        label = f"MF-{_FAMILY[deep]}"
        rows.append((label, label.lower(), b.total, mf, b.real))
    return rows


def _trials(
    experiment: str,
    budgets: dict[str, ChainBudgets],
    seeds: Sequence[int],
    env_kwargs: dict[str, Any] | None = None,
) -> list[Trial]:
    rows = []
    for env_id, b in budgets.items():
        settings = {
            "env_kwargs": dict(env_kwargs or {}),
            "eval_every": b.eval_every,
            "eval_max_steps": b.eval_max_steps,
        }
        rows += chain_rows(env_id, _chain_label(env_id), _rows(env_id, b), settings, b.seeds)
    return trial_grid(experiment, rows, seeds)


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
    """The return level of a chain's table and the learner it comes from: ``share`` of the way
    from the runs' first greedy return (the mean over every run, before learning) to the best
    learner's mean final one; NaN when no learner ends above that start.

    Example:
        >>> run = lambda g0, g: {"curve": {"greedy_return": [g0, g]}}
        >>> level_target({"a": [run(0.0, 100.0), run(0.0, 80.0)], "b": [run(0.0, 50.0)]})
        (81.0, 'a')
        >>> level_target({"a": [run(-500.0, -100.0)]})
        (-140.0, 'a')
        >>> level_target({"a": [run(-200.0, -200.0)]})
        (nan, 'a')
    """
    finals = {label: float(np.mean([_final(r) for r in rs])) for label, rs in groups.items()}
    if not finals:
        return float("nan"), ""
    start = float(np.mean([r["curve"]["greedy_return"][0] for rs in groups.values() for r in rs]))
    best = max(finals, key=lambda k: finals[k])
    if not finals[best] > start:
        return float("nan"), best
    return start + share * (finals[best] - start), best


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
        if np.isfinite(target):
            to = [to_level(r, target, costs) for r in rs]
            reached[label] = to
            cens = [(n, ok) for n, _, ok in to]
            to_n = mean_std([n for n, _, _ in to], 0) + censored_note(cens)
            to_c = mean_std([c for _, c, _ in to], 0)
        else:
            to_n = to_c = "n/a (no level: no learner ends above the start)"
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
                "real samples to the level": to_n,
                "cost to the level": to_c,
                "wall-clock (s)": mean_std([r["wall_time"] for r in rs], 1),
            }
        )
    return rows, reached, target, best


def _ratio_rows(reached: dict[str, list[tuple[float, float, bool]]]) -> list[dict[str, str]]:
    """Every learner that uses the cheap level against the best Direct learner (the top only):
    the ratio of real samples and of total cost to the level, with 95% bootstrap CIs."""
    direct = [k for k in reached if row_name(k).startswith(("Direct", "GPQ", "GP-VI"))]
    direct = [k for k in direct if row_name(k) not in _MULTI_FIDELITY]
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


def _summary_row(
    chain: str,
    target: float,
    best: str,
    reached: dict[str, list[tuple[float, float, bool]]],
    ratios: list[dict[str, str]],
) -> dict[str, str]:
    """One chain's line of the summary: its level, the best learners, and every multi-fidelity
    learner's real samples to the level against the best top-only learner's."""
    row = {
        "chain": chain,
        "level (greedy return)": fmt(target, 1) if np.isfinite(target) else "none",
        "best final return": row_name(best),
    }

    def first(measure: int) -> str:
        if not reached:
            return "n/a"
        key = min(
            reached,
            key=lambda k: (
                -sum(ok for *_, ok in reached[k]),
                float(np.mean([t[measure] for t in reached[k]])),
            ),
        )
        return row_name(key)

    row["fewest real samples to the level"] = first(0)
    row["cheapest to the level"] = first(1)
    against = {r["learner"]: r for r in ratios}
    runs = {row_name(k): v for k, v in reached.items()}
    parts = []
    for name in (
        *_MULTI_FIDELITY,
        *sorted({r["learner"] for r in ratios if r["learner"].startswith("AgentSwitching")}),
    ):
        if name in against:
            r, ok = against[name], sum(ok for *_, ok in runs[name])
            part = f"{name} {ok}/{len(runs[name])}"
            if ok:  # a ratio of runs that all stop short of the level says nothing
                part += f", {r['ratio of real samples to the level']} {r['95% CI']}"
            parts.append(part)
    row["multi-fidelity learners: runs at the level, real samples / best top-only's [95% CI]"] = (
        "; ".join(parts) or "n/a"
    )
    return row


def _figure(
    groups: dict[str, list[Result]], costs: np.ndarray, target: float, out: Path, name: str
) -> list[dict[str, Any]]:
    """Greedy return at the top against real samples and against total cost."""
    import matplotlib.pyplot as plt

    fig, axes = subplots(2, width=4.2)
    cmap = plt.get_cmap("tab10" if len(groups) <= 10 else "tab20")
    colours = [cmap(i % cmap.N) for i in range(len(groups))]
    csv_rows: list[dict[str, Any]] = []
    for (label, rs), colour in zip(groups.items(), colours, strict=False):
        style: dict[str, Any] = {"color": colour}
        if row_name(label) in _MULTI_FIDELITY:
            style.update(lw=2.0)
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
        summary.append(_summary_row(chain, target, best, reached, ratios))
        level = (
            f"Level: greedy return {fmt(target, 1)}, {LEVEL_SHARE:.0%} of the way from the runs' "
            f"first greedy return to the best mean final one ({row_name(best)})"
            if np.isfinite(target)
            else f"No level: no learner's mean final return is above the runs' first one (best: "
            f"{row_name(best)})"
        )
        notes += [
            f"## {chain}",
            f"{level}; costs per level {costs.tolist()}.",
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
        "both families on the suite chains (CartPole, Acrobot, MountainCar and Pendulum with "
        "2 and 3 levels, LunarLander, HalfCheetah, Hopper): real samples and total cost to a "
        "greedy-return level",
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
