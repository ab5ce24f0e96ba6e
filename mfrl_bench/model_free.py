"""The model-free experiments: reward and value-change (LaserNav).

They run on the paper's 3-level laser chain (``mf_gym/LaserNav-v0``, 7 beams). ``vi-vs-q`` lives
in :mod:`mfrl_bench.vi_vs_q`, ``sparse`` in :mod:`mfrl_bench.sparse`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mfrl_bench.grid import Row, chain_rows, trial_grid
from mfrl_bench.plotting import (
    on_grid,
    save,
    shaded,
    shaded_ragged,
    subplots,
    write_csv,
    write_summary,
)
from mfrl_bench.settings import budgets
from mfrl_bench.spec import Experiment, Trial
from mfrl_bench.tables import (
    Result,
    bootstrap_ratio,
    by_label,
    censored_note,
    fmt,
    markdown_table,
    mean_std,
    running_level,
    samples_to_level,
)

__all__ = ["EXPERIMENTS"]

LASERNAV = "mf_gym/LaserNav-v0"
LASERNAV180 = "mf_gym/LaserNav180-v0"

#: The paper's headline for the model-free learner (Suryan et al., abstract).
PAPER_MODEL_FREE = "up to 60% fewer real samples than the baselines"


def _reward_figure(
    groups: dict[str, list[Result]], out: Path, name: str, title: str
) -> list[dict[str, Any]]:
    """Cumulative reward of the real samples and the greedy return, against real samples."""
    fig, axes = subplots(2, width=4.2)
    csv_rows: list[dict[str, Any]] = []
    for label, rs in groups.items():
        cums = [np.cumsum(r["top_rewards"]) for r in rs]
        shaded_ragged(axes[0, 0], cums, label)
        x, g = on_grid(
            [np.asarray(r["curve"]["top"]) for r in rs],
            [np.asarray(r["curve"]["greedy_return"]) for r in rs],
        )
        shaded(axes[0, 1], x, g, label)
        for r, c in zip(rs, cums, strict=True):
            every = max(1, len(c) // 200)
            csv_rows += [
                {
                    "learner": label,
                    "seed": r["trial"]["seed"],
                    "real_samples": i + 1,
                    "cumulative_reward": float(c[i]),
                }
                for i in range(0, len(c), every)
            ]
    axes[0, 0].set_ylabel("cumulative reward of the real samples")
    axes[0, 1].set_ylabel("greedy return at the top")
    for ax in axes[0]:
        ax.set_xlabel("real (top-level) samples")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title)
    save(fig, out / f"{name}.png")
    header = ["learner", "seed", "real_samples", "cumulative_reward"]
    write_csv(out / f"{name}.csv", csv_rows, header)
    return csv_rows


def _cum_rows(groups: dict[str, list[Result]], at: int) -> list[dict[str, str]]:
    rows = []
    for label, rs in groups.items():
        cum = [float(np.sum(r["top_rewards"][:at])) for r in rs]
        n = [len(r["top_rewards"]) for r in rs]
        per = [float(np.mean(r["top_rewards"])) for r in rs if len(r["top_rewards"])]
        rows.append(
            {
                "learner": label,
                "real samples": mean_std(n, 0),
                f"cumulative reward, first {at} real samples": mean_std(cum, 0),
                "mean reward per real sample": mean_std(per, 1) if per else "nan",
                "wall-clock (s)": mean_std([r["wall_time"] for r in rs], 1),
            }
        )
    return rows


# ---------------------------------------------------------------------- reward
#: Real samples per mean of the running reward per step: 100 steps hold about five collisions
#: of an untrained robot in the cluttered arena, so one collision moves the level by 0.5.
LEVEL_WINDOW = 100
#: The reward level every learner is timed to: this share of the best learner's final level.
LEVEL_SHARE = 0.9
#: The rows that learn nothing: the floor and the ceiling of the table.
SCRIPTED = ("random", "avoider")
#: The paper's simulator budget of Frozen and Transferred (Suryan et al. §5.2).
PAPER_SIM_SAMPLES = 100


@dataclass(frozen=True)
class RewardBudgets:
    """The budgets of one chain's ``reward`` table (measured choices: docs/results.md).

    Attributes:
        gp_real: Real (top-level) samples of the GP learners.
        mf_total: GPQ-MFRL's budget over all levels (it stops at ``gp_real`` real samples).
        deep_real: Real samples of the deep learners (DQN, PPO) and of AgentSwitching.
        deep_sim: The second, large simulator budget of Frozen/Transferred around DQN and PPO.
        scripted_real: Real samples of the random policy and the avoider.
        eval_every: Samples (all levels) between two greedy evaluations, for every learner.
        eval_max_steps: Cap on an evaluation episode.
        families: The inner learners that get rows (``gpq``, ``dqn``, ``ppo``).
        agent_switching: Whether AgentSwitching-DQN gets a row.
        deep_paper_sim: Whether DQN and PPO get Frozen/Transferred rows with the paper's 100
            simulator samples too (GPQ always does).
    """

    gp_real: int
    mf_total: int
    deep_real: int
    deep_sim: int
    scripted_real: int
    eval_every: int
    eval_max_steps: int
    families: tuple[str, ...] = ("gpq", "dqn", "ppo")
    agent_switching: bool = True
    deep_paper_sim: bool = True


#: Budgets per chain for the full run and for ``--smoke`` (``hyperparams/reward_budgets.yml``).
REWARD_BUDGETS: dict[str, RewardBudgets] = budgets("reward_budgets", "full", RewardBudgets)
_SMOKE_BUDGETS, _SMOKE_180 = (
    budgets("reward_budgets", "smoke", RewardBudgets)[k] for k in ("default", LASERNAV180)
)

#: Display names of the inner learners.
_FAMILY = {"gpq": "GPQ", "dqn": "DQN", "ppo": "PPO"}


def _chain_label(env_id: str) -> str:
    return env_id.removeprefix("mf_gym/").removesuffix("-v0")


def _reward_rows(
    env_id: str, b: RewardBudgets
) -> list[tuple[str, str, int, dict[str, Any], int | None]]:
    """``(label, learner, steps, params, top_steps)`` of every row of one chain's table."""
    rows: list[tuple[str, str, int, dict[str, Any], int | None]] = []
    for family in b.families:
        name = _FAMILY[family]
        real = b.gp_real if family == "gpq" else b.deep_real
        sims = [PAPER_SIM_SAMPLES] if family == "gpq" or b.deep_paper_sim else []
        sims += [] if family == "gpq" else [b.deep_sim]
        if family == "gpq":
            rows.append(("GPQ-MFRL", "gpq-mfrl", b.mf_total, {}, b.gp_real))
            rows.append(("GPQ", "direct", real, {"learner": "gpq"}, None))
        else:
            rows.append((f"Direct {name}", "direct", real, {"learner": family}, None))
        for sim in sims:
            for kind in ("frozen", "transferred"):
                params = {"learner": family, "sim_samples": sim}
                rows.append((f"{kind.title()} {name}, {sim} sim", kind, real, params, None))
    if b.agent_switching:
        # the agent pays 0.01 reward per unit of cost (a real sample: 1 of about 15 a step),
        # so it has a reason to learn below; its real samples stop at the deep budget
        params = {"learner": "dqn", "cost_penalty": 0.01, "switch_penalty": 0.1}
        rows.append(("AgentSwitching DQN", "agent-switching", 4 * b.deep_real, params, b.deep_real))
    for scripted in SCRIPTED:
        rows.append((scripted, "direct", b.scripted_real, {"learner": scripted}, None))
    return rows


def _reward_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    rows = []
    for env_id, full in REWARD_BUDGETS.items():
        b = (_SMOKE_180 if env_id == LASERNAV180 else _SMOKE_BUDGETS) if smoke else full
        settings = {"eval_every": b.eval_every, "eval_max_steps": b.eval_max_steps}
        rows += chain_rows(env_id, _chain_label(env_id), _reward_rows(env_id, b), settings)
    return trial_grid("reward", rows, seeds)


def _row_name(label: str) -> str:
    return label.split(": ", 1)[-1]


def _mean(rewards: np.ndarray) -> float:
    """The mean reward, NaN for a run without real samples (it never reached the top)."""
    return float(np.mean(rewards)) if len(rewards) else float("nan")


def _chosen(label: str) -> bool:
    """Whether the row's learner chooses its own number of real samples (AgentSwitching)."""
    return _row_name(label).startswith("AgentSwitching")


def _level_target(groups: dict[str, list[Result]], window: int) -> tuple[float, str]:
    """The best learner's final level (mean over seeds of its last ``window`` real rewards)
    and its label; the scripted rows do not count."""
    finals = {
        label: float(np.mean([np.mean(r["top_rewards"][-window:]) for r in rs]))
        for label, rs in groups.items()
        if _row_name(label) not in SCRIPTED and all(len(r["top_rewards"]) for r in rs)
    }
    if not finals:
        return float("nan"), ""
    best = max(finals, key=lambda k: finals[k])
    return finals[best], best


def _reward_level_rows(
    groups: dict[str, list[Result]], window: int, share: float
) -> tuple[list[dict[str, str]], dict[str, list[tuple[float, bool]]], float, str]:
    """One row per learner of a chain: real-sample reward, levels, samples to the target."""
    best, best_label = _level_target(groups, window)
    target = best - (1.0 - share) * abs(best)
    # over the real samples every run took that took any (AgentSwitching chooses how many)
    fixed = [
        n for k, rs in groups.items() for r in rs if not _chosen(k) if (n := len(r["top_rewards"]))
    ]
    common = min(fixed or [0])
    rows, reached = [], {}
    for label, rs in groups.items():
        real = [len(r["top_rewards"]) for r in rs]
        sim = [int(np.sum(r["samples_per_fidelity"][:-1])) for r in rs]
        to = [samples_to_level(r["top_rewards"], target, window) for r in rs]
        reached[label] = to
        greedy = [float(r["curve"]["greedy_return"][-1]) for r in rs]
        rows.append(
            {
                "learner": _row_name(label),
                "real samples": mean_std(real, 0),
                "simulator samples": mean_std(sim, 0),
                "N: real samples every run took": str(common),
                "cumulative real reward, first N": mean_std(
                    [float(np.sum(r["top_rewards"][:common])) for r in rs], 0
                ),
                "reward / real sample": mean_std([_mean(r["top_rewards"]) for r in rs]),
                f"final level (last {window})": mean_std(
                    [_mean(r["top_rewards"][-window:]) for r in rs]
                ),
                "real samples to the level": mean_std([n for n, _ in to], 0) + censored_note(to),
                "final greedy return": mean_std(greedy),
                "wall-clock (s)": mean_std([r["wall_time"] for r in rs], 1),
            }
        )
    return rows, reached, target, best_label


def _reward_ratio_rows(
    reached: dict[str, list[tuple[float, bool]]], learner: str
) -> list[dict[str, str]]:
    """``learner`` / every learning baseline in real samples to the level, with 95% CIs.

    The best baseline reaches the level in the most runs, and among those needs the fewest real
    samples on average. A run that never reaches the level counts its real samples, a lower
    bound: when some of the learner's runs never reach it the ratio is a lower bound (``≥``),
    when some of the baseline's do it is an upper bound (``≤``), and when both, neither.
    """
    if learner not in reached:
        return []
    baselines = [k for k in reached if k != learner and _row_name(k) not in SCRIPTED]

    def rank(k: str) -> tuple[int, float]:
        return (-sum(ok for _, ok in reached[k]), float(np.mean([n for n, _ in reached[k]])))

    best = min(baselines, key=rank, default=None)
    rows = []
    num = [n for n, _ in reached[learner]]
    learner_missed = sum(not ok for _, ok in reached[learner])
    never_up = not any(num)  # no real sample in any run: no ratio at all
    for k in sorted(baselines, key=rank):
        den = [n for n, _ in reached[k]]
        ratio, low, high = bootstrap_ratio(num, den, paired=len(num) == len(den))
        missed = sum(not ok for _, ok in reached[k])
        bound = {(True, False): "≥ ", (False, True): "≤ ", (True, True): "unbounded: "}
        prefix = bound.get((learner_missed > 0, missed > 0), "")
        text = "n/a: no real sample in any run" if never_up else prefix + fmt(ratio, 2)
        rows.append(
            {
                "learner": _row_name(learner),
                "baseline": _row_name(k) + (" (best)" if k == best else ""),
                "ratio of real samples to the level": text,
                "95% CI (seeds resampled)": "n/a"
                if never_up
                else f"[{fmt(low, 2)}, {fmt(high, 2)}]",
                "runs that never reached it (learner, baseline)": f"{learner_missed}, {missed}",
                "paper": PAPER_MODEL_FREE,
            }
        )
    return rows


def _reward_figure_levels(
    groups: dict[str, list[Result]], out: Path, name: str, title: str, target: float, window: int
) -> list[dict[str, Any]]:
    """Average cumulative real reward (cumulative reward / real samples so far), running reward
    per step and greedy return, against real samples; the CSV holds the cumulative reward."""
    import matplotlib.pyplot as plt

    fig, axes = subplots(3, width=4.0, height=3.4)
    colours = plt.get_cmap("tab20")(np.linspace(0, 1, max(len(groups), 2)))
    csv_rows: list[dict[str, Any]] = []
    for (label, rs), colour in zip(groups.items(), colours, strict=False):
        scripted = _row_name(label) in SCRIPTED
        style = {"color": colour, "ls": "--" if scripted else "-"}
        if _row_name(label) == "GPQ-MFRL":
            style.update(color="k", lw=2.2)
        length = max(len(r["top_rewards"]) for r in rs)
        cum = np.full((len(rs), length), np.nan)
        lvl = np.full((len(rs), length), np.nan)
        for i, r in enumerate(rs):
            c = np.cumsum(r["top_rewards"])
            cum[i, : len(c)] = c / np.arange(1, len(c) + 1)  # the average cumulative reward
            run = running_level(r["top_rewards"], window)
            lvl[i, window - 1 : window - 1 + len(run)] = run
        x = np.arange(1, length + 1)
        shaded(axes[0, 0], x, cum, _row_name(label), **style)
        shaded(axes[0, 1], x, lvl, _row_name(label), **style)
        gx, g = on_grid(
            [np.asarray(r["curve"]["top"]) for r in rs],
            [np.asarray(r["curve"]["greedy_return"]) for r in rs],
        )
        shaded(axes[0, 2], gx, g, _row_name(label), **style)
        every = max(1, length // 200)
        for r in rs:
            c = np.cumsum(r["top_rewards"])
            run = running_level(r["top_rewards"], window)
            for i in range(0, len(c), every):
                k = i - (window - 1)
                csv_rows.append(
                    {
                        "chain": r["trial"]["env_id"],
                        "learner": _row_name(label),
                        "seed": r["trial"]["seed"],
                        "real_samples": i + 1,
                        "cumulative_reward": float(c[i]),
                        "running_reward_per_step": float(run[k]) if 0 <= k < len(run) else "",
                    }
                )
    if np.isfinite(target):
        axes[0, 1].axhline(target, color="k", lw=0.8, ls=":", label="target level")
    axes[0, 0].set_ylabel("average cumulative reward of the real samples")
    axes[0, 1].set_ylabel(f"reward per real sample (running, {window})")
    axes[0, 2].set_ylabel("greedy return at the top")
    for ax in axes[0]:
        ax.set_xlabel("real (top-level) samples")
        ax.set_xscale("symlog", linthresh=window)
    axes[0, 1].legend(fontsize=5, ncol=2)
    fig.suptitle(title)
    save(fig, out / f"{name}.png")
    return csv_rows


def _reward_analyse(results: Sequence[Result], out: Path) -> list[str]:
    by_chain: dict[str, list[Result]] = {}
    for r in results:
        by_chain.setdefault(r["trial"]["env_id"], []).append(r)
    all_rows: list[dict[str, str]] = []
    notes: list[str] = []
    figures, csv_rows, ratio_csv = [], [], []
    for env_id, rs in by_chain.items():
        chain = _chain_label(env_id)
        groups = by_label(rs)
        rows, reached, target, best = _reward_level_rows(groups, LEVEL_WINDOW, LEVEL_SHARE)
        name = f"reward_{chain.lower()}"
        csv_rows += _reward_figure_levels(
            groups,
            out,
            name,
            f"{chain}: GPQ-MFRL against both families, real-world reward",
            target,
            LEVEL_WINDOW,
        )
        figures.append(f"{name}.png")
        ratios = _reward_ratio_rows(reached, f"{chain}: GPQ-MFRL")
        ratio_csv += [{"chain": chain, **row} for row in ratios]
        all_rows += [{"chain": chain, **row} for row in rows]
        notes += [
            f"## {chain}",
            f"Target level: {fmt(target, 2)} reward per real sample = {LEVEL_SHARE:.0%} of the "
            f"best final level ({_row_name(best)}), the running mean over {LEVEL_WINDOW} real "
            "samples.",
            markdown_table(ratios),
        ]
    write_csv(out / "reward.csv", csv_rows)
    write_csv(out / "ratios.csv", ratio_csv)
    notes += [
        "Every row runs on the same seeds and is evaluated the same way: the reward of every "
        "real (top-level) sample, and a greedy episode at the top every few samples. "
        "Frozen and Transferred learn first in the kinematic level (not counted as real "
        "samples); AgentSwitching chooses its level itself. A run that never reaches the "
        "level counts all its real samples (a lower bound). The confidence intervals are "
        "percentile bootstraps over seeds (10 000 replicates, paired: the same seeds "
        "resampled for both learners)."
    ]
    return write_summary(
        out,
        "reward: GPQ-MFRL against GPQ, DQN and PPO baselines, AgentSwitching, random, avoider",
        all_rows,
        notes,
        figures,
        ["reward.csv", "ratios.csv"],
    )


# ---------------------------------------------------------------------- value-change
#: Probe states of the ``levels`` extra in ``--smoke`` (the full run uses all 2187): each
#: evaluation costs one Q prediction per probe, level and action.
_SMOKE_PROBES = 27


def _value_change_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    total, every = (150, 30) if smoke else (2000, 250)
    settings = {
        "eval_every": every,
        "eval_max_steps": 30 if smoke else 200,
        "extras": ("levels",),
        "max_probes": _SMOKE_PROBES if smoke else None,
    }
    return trial_grid("value-change", [Row("gpq-mfrl", LASERNAV, total, settings=settings)], seeds)


def _value_change_analyse(results: Sequence[Result], out: Path) -> list[str]:
    sum_v = [np.asarray(r["curve"]["sum_v"]) for r in results]  # (m, d)
    std = [np.asarray(r["curve"]["mean_std"]) for r in results]
    steps = [np.asarray(r["curve"]["step"]) for r in results]
    d = sum_v[0].shape[1]
    fig, axes = subplots(2, width=4.2)
    csv_rows: list[dict[str, Any]] = []
    rows = []
    for k in range(d):
        change = []
        for v in sum_v:
            prev = np.abs(v[:-1, k])
            with np.errstate(divide="ignore", invalid="ignore"):
                pct = 100.0 * np.abs(np.diff(v[:, k])) / np.where(prev > 0, prev, np.nan)
            change.append(np.concatenate([[np.nan], pct]))
        x, runs = on_grid(steps, change)
        shaded(axes[0, 0], x, runs, f"level {k}")
        x, runs_std = on_grid(steps, [s[:, k] for s in std])
        shaded(axes[0, 1], x, runs_std, f"level {k}")
        for r, c, s in zip(results, change, std, strict=True):
            for i, t in enumerate(r["curve"]["step"]):
                csv_rows.append(
                    {
                        "level": k,
                        "seed": r["trial"]["seed"],
                        "step": int(t),
                        "pct_change_sum_v": float(c[i]),
                        "mean_std": float(s[i, k]),
                    }
                )
        last = [float(c[-1]) for c in change]
        rows.append(
            {
                "level": str(k),
                "seeds": str(len(results)),
                "last % change of ΣV": mean_std(last, 2),
                "final mean std": mean_std([float(s[-1, k]) for s in std], 2),
                "initial mean std": mean_std([float(s[0, k]) for s in std], 2),
            }
        )
    axes[0, 0].set_ylabel("% change of ΣV between evaluations")
    axes[0, 0].set_yscale("symlog", linthresh=1.0)
    axes[0, 1].set_ylabel("mean posterior std of Q")
    for ax in axes[0]:
        ax.set_xlabel("samples, all levels")
    axes[0, 0].legend()
    fig.suptitle("GPQ-MFRL on LaserNav: how each level's Q settles")
    save(fig, out / "value_change.png")
    write_csv(out / "value_change.csv", csv_rows)
    n_probes = {int(r["trial"].get("max_probes") or 2187) for r in results}
    notes = [
        "ΣV and the mean std are over the paper's probe readings {1, 3, 5}^7 (3^7 = 2187 laser "
        f"scans; {', '.join(map(str, sorted(n_probes)))} of them here, evenly spaced when "
        "fewer), evaluated for every level's GP at each evaluation. On a wider fan "
        "(LaserNav180) the 7 values are spread over 7 contiguous beam sectors; on an "
        "observation of fewer than 7 dimensions a seeded random walk at the lowest level "
        "gives 32 probes instead."
    ]
    return write_summary(
        out,
        "value-change: GPQ-MFRL per level",
        rows,
        notes,
        ["value_change.png"],
        ["value_change.csv"],
    )


#: The experiments of this module, in ``mfrl list`` order.
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "reward",
        "real-world reward and real samples to a reward level: GPQ-MFRL vs GPQ/DQN/PPO "
        "baselines, AgentSwitching, random, avoider (LaserNav, LaserNav180)",
        _reward_trials,
        _reward_analyse,
        5,
    ),
    Experiment(
        "value-change",
        "% change of sum V and mean std over time, per level (GPQ-MFRL, LaserNav)",
        _value_change_trials,
        _value_change_analyse,
        3,
    ),
)
