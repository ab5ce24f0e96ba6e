"""deep: MF-DQN against the deep baselines around DQN (and MF-SAC against those around SAC).

Beyond the paper. On every chain the rows are MF-DQN and Direct, Frozen, Transferred and
AgentSwitching around SB3's DQN, all with the same network size and DQN settings
(:data:`DQN_SETTINGS`, a generic choice for budgets of a few thousand samples, not tuned on
these chains). Frozen and Transferred learn ``sim`` samples at the lowest level first;
AgentSwitching picks its level itself with a cost penalty derived from the chain
(:func:`cost_penalty`); MF-DQN and AgentSwitching stop at the real-sample budget of the others.

**What is timed.** Real (top-level) samples until the learner reaches a level: where the reward
of a step says how well the learner does (Highway: speed and lane, LaserNav: clearance), the
running reward per real sample over ``window`` samples, as the ``reward`` experiment measures it
([`samples_to_level`][mfrl_bench.tables.samples_to_level]); on the episodic suite
chains, whose step reward is the same whatever the policy (Acrobot, MountainCar: -1), the greedy
return at the top (evaluated every ``eval_every`` samples, not counted), as the running mean of
``window`` consecutive evaluations. The level is :data:`LEVEL_SHARE` of the way from where the
runs start (the mean first running value of every run) to the best row's final level; a chain
where no row ends above the start gets no level (nothing was learned). A run that never reaches
it counts all its real samples (a lower bound). The ratio of MF-DQN's real samples to each
baseline's comes with a paired percentile bootstrap CI over seeds
([`bootstrap_ratio`][mfrl_bench.tables.bootstrap_ratio]).

**MF-SAC** (Box actions, PendulumMF) runs outside ``mfrl reproduce``: the greedy evaluation of
[`GreedyEvaluation`][mf_agents.common.callbacks.GreedyEvaluation] casts an action to an
``int``, which a ``Box`` chain refuses. ``python -m mfrl_bench.deep sac`` runs its
trials with the same learners and budgets through :func:`run_reward_trial` (the per-step reward
of the real samples, no greedy evaluation) and writes the same tables.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mfrl_bench.grid import chain_rows, trial_grid
from mfrl_bench.plotting import save, shaded, subplots, write_csv, write_summary
from mfrl_bench.settings import budgets, hyperparams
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
    running_level,
    samples_to_level,
)

__all__ = [
    "BUDGETS",
    "DQN_SETTINGS",
    "EXPERIMENTS",
    "LEVEL_SHARE",
    "SAC_BUDGETS",
    "SAC_SETTINGS",
    "DeepBudget",
    "cost_penalty",
    "run_reward_trial",
    "samples_to_return_level",
]

#: The level every row is timed to: this share of the way from the runs' start to the best
#: row's final level.
LEVEL_SHARE = 0.9

_SETTINGS = hyperparams("deep")
#: DQN settings of every DQN row and of MF-DQN (whose defaults they are): 64x64 networks,
#: Adam 1e-3, batches of 64 every 4 samples after 200, a target copy every 250 samples,
#: ε from 1 to 0.05 over the first 20 % of the budget, γ = 0.99 (``hyperparams/deep.yml``).
DQN_SETTINGS: dict[str, Any] = _SETTINGS["dqn"]
#: SAC settings of every SAC row and of MF-SAC: 64x64 networks, Adam 1e-3, a batch of 64 every
#: sample after 200, τ = 0.005, automatic entropy, γ = 0.99 (``hyperparams/deep.yml``).
SAC_SETTINGS: dict[str, Any] = _SETTINGS["sac"]


@dataclass(frozen=True)
class DeepBudget:
    """One chain's budgets and how it is timed.

    Attributes:
        real: Real (top-level) samples of every row.
        sim: Samples at the lowest level before the top (Frozen, Transferred).
        mf_total: Budget over all levels of MF-DQN / MF-SAC and AgentSwitching.
        measure: ``"reward"`` (running reward per real sample) or ``"return"`` (greedy return).
        window: Real samples (``"reward"``) or evaluations (``"return"``) per running mean.
        eval_every: Samples between two greedy evaluations.
        eval_max_steps: Cap on an evaluation episode.
        seeds: At most this many seeds on this chain (the dear ones run fewer).
    """

    real: int
    sim: int
    mf_total: int
    measure: str
    window: int
    eval_every: int
    eval_max_steps: int | None = None
    seeds: int = 5


#: The DQN family's chains (measured choices: docs/results.md, "deep"; the budgets of this
#: module are ``hyperparams/deep_budgets.yml``).
BUDGETS: dict[str, DeepBudget] = budgets("deep_budgets", "dqn", DeepBudget)
_SMOKE: dict[str, DeepBudget] = budgets("deep_budgets", "dqn_smoke", DeepBudget)
#: The SAC family's chain (``python -m mfrl_bench.deep sac``).
SAC_BUDGETS: dict[str, DeepBudget] = budgets("deep_budgets", "sac", DeepBudget)
_SAC_SMOKE: dict[str, DeepBudget] = budgets("deep_budgets", "sac_smoke", DeepBudget)


#: Columns of ``ratios.csv`` (written with its header even when no run has a ratio, as in a
#: one-seed smoke run).
RATIO_COLUMNS = (
    "chain",
    "learner",
    "baseline",
    "ratio of real samples to the level",
    "95% CI (seeds resampled)",
    "runs that never reached it (learner, baseline)",
)


def cost_penalty(env_id: str, probe: int = 500) -> float:
    """AgentSwitching's reward reduction per unit of cost: a real sample costs a tenth of the
    chain's reward range, ``0.1 · (r_max - r_min) / c_top``.

    The range is the chain's declared one, else that of ``probe`` random-action samples at the
    lowest level (a constant reward counts as a range of ``max(|r|, 1)``).
    """
    import gymnasium as gym

    import mf_gym  # noqa: F401  (registers the chains)

    env = gym.make(env_id)
    chain = env.unwrapped
    declared = chain.reward_range  # type: ignore[attr-defined]
    if declared is not None:
        lo, hi = declared
    else:
        env.reset(seed=0, options={"fidelity": 0})
        env.action_space.seed(0)
        rewards = []
        for _ in range(probe):
            _, r, term, trunc, _ = env.step(env.action_space.sample())
            rewards.append(float(r))
            if term or trunc:
                env.reset(options={"fidelity": 0})
        lo, hi = min(rewards), max(rewards)
    width = hi - lo if hi - lo > 1e-12 else max(abs(hi), 1.0)
    top_cost = float(chain.costs[-1])  # type: ignore[attr-defined]
    env.close()
    return 0.1 * width / top_cost


def _label(env_id: str) -> str:
    return env_id.removeprefix("mf_gym/").removesuffix("-v0")


def _rows(
    env_id: str, b: DeepBudget, family: str, smoke: bool = False
) -> list[tuple[str, str, int, dict[str, Any], int | None]]:
    """``(label, learner, steps, params, top_steps)`` of one chain's rows for ``family``
    (``"dqn"`` or ``"sac"``); ``smoke`` starts learning after 20 samples."""
    if family == "dqn":
        settings, inner, name, mf = DQN_SETTINGS, "dqn", "DQN", ("MF-DQN", "mf-dqn")
    else:
        settings, inner, name, mf = SAC_SETTINGS, "sb3-sac", "SAC", ("MF-SAC", "mf-sac")
    if smoke:
        settings = {**settings, "learning_starts": 20}
    mf_params = {k: v for k, v in settings.items() if k != "policy_kwargs"}
    mf_params["net_arch"] = tuple(settings["policy_kwargs"]["net_arch"])
    base = {"learner": inner, **settings}
    switching = {**base, "cost_penalty": cost_penalty(env_id)}
    return [
        (mf[0], mf[1], b.mf_total, mf_params, b.real),
        (f"Direct {name}", "direct", b.real, base, None),
        (f"Frozen {name}", "frozen", b.real, {**base, "sim_samples": b.sim}, None),
        (f"Transferred {name}", "transferred", b.real, {**base, "sim_samples": b.sim}, None),
        (f"AgentSwitching {name}", "agent-switching", b.mf_total, switching, b.real),
    ]


def _trials(
    budgets: dict[str, DeepBudget],
    family: str,
    seeds: Sequence[int],
    experiment: str,
    smoke: bool = False,
) -> list[Trial]:
    rows = []
    for env_id, b in budgets.items():
        settings = {"eval_every": b.eval_every, "eval_max_steps": b.eval_max_steps}
        table = _rows(env_id, b, family, smoke)
        rows += chain_rows(env_id, _label(env_id), table, settings, b.seeds)
    return trial_grid(experiment, rows, seeds)


def _deep_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    return _trials(_SMOKE if smoke else BUDGETS, "dqn", seeds, "deep", smoke)


# ---------------------------------------------------------------------- measures
def samples_to_return_level(
    top: Sequence[float] | np.ndarray,
    returns: Sequence[float] | np.ndarray,
    target: float,
    window: int,
) -> tuple[float, bool]:
    """Real samples at the first evaluation where the mean of the last ``window`` greedy
    returns reaches ``target``, and whether it did (else the last evaluation's real samples, a
    lower bound).

    Args:
        top: Real samples at each evaluation, shape ``(m,)``.
        returns: Greedy return at each evaluation, shape ``(m,)``.
        target: The return level.
        window: Evaluations per running mean, ``>= 1``.

    Raises:
        ValueError: When ``top`` and ``returns`` differ in length or are empty.

    Example:
        >>> samples_to_return_level([0, 10, 20, 30], [-5.0, -1.0, -1.0, -1.0], -1.5, 2)
        (20.0, True)
        >>> samples_to_return_level([0, 10], [-5.0, -4.0], -1.5, 2)
        (10.0, False)
    """
    x = np.asarray(top, dtype=np.float64).reshape(-1)
    y = np.asarray(returns, dtype=np.float64).reshape(-1)
    if x.size == 0 or x.size != y.size:
        raise ValueError(f"top and returns need equal, non-zero lengths: {x.size}, {y.size}")
    level = running_level(y, min(window, y.size))
    hit = np.flatnonzero(level >= target)
    if hit.size:
        return float(x[hit[0] + min(window, y.size) - 1]), True
    return float(x[-1]), False


def _level_series(r: Result, b: DeepBudget) -> tuple[np.ndarray, np.ndarray]:
    """Real samples and the running level of one run (the figure's curve)."""
    if b.measure == "reward":
        lvl = running_level(r["top_rewards"], b.window)
        return np.arange(b.window, b.window + len(lvl), dtype=np.float64), lvl
    c = r["curve"]
    y = np.asarray(c["greedy_return"], dtype=np.float64)
    w = min(b.window, len(y))
    return np.asarray(c["top"], dtype=np.float64)[w - 1 :], running_level(y, w)


def _final(r: Result, b: DeepBudget) -> float:
    """The run's final level: the mean of its last ``window`` real rewards or evaluations; NaN
    for a run with fewer (its level was never measured over a whole window)."""
    if b.measure == "reward":
        rw = r["top_rewards"]
        return float(np.mean(rw[-b.window :])) if len(rw) >= b.window else float("nan")
    y = np.asarray(r["curve"]["greedy_return"])
    return float(np.mean(y[-b.window :])) if len(y) else float("nan")


def _to_level(r: Result, b: DeepBudget, target: float) -> tuple[float, bool]:
    if b.measure == "reward":
        return samples_to_level(r["top_rewards"], target, b.window)
    c = r["curve"]
    return samples_to_return_level(c["top"], c["greedy_return"], target, b.window)


def _chain_tables(
    env_id: str, rs: list[Result], b: DeepBudget, mf_label: str
) -> tuple[list[dict[str, str]], list[dict[str, str]], float, float]:
    """The per-learner rows and MF / baseline ratio rows of one chain, its target level and
    where the runs start."""
    groups = by_label(rs)
    finals = {k: float(np.nanmean([_final(r, b) for r in v])) for k, v in groups.items()}
    finals = {k: v for k, v in finals.items() if np.isfinite(v)}
    best = max(finals.values()) if finals else float("nan")
    starts = [float(y[0]) for r in rs if len(y := _level_series(r, b)[1])]
    start = float(np.mean(starts)) if starts else float("nan")
    # LEVEL_SHARE of the way from where the runs start to the best final level; none when no
    # row ends above the start (nothing was learned: every run would "reach" it at once)
    target = start + LEVEL_SHARE * (best - start) if best > start else float("nan")
    costs = chain_costs(env_id)
    reached = {
        k: [_to_level(r, b, target) if np.isfinite(target) else (np.nan, False) for r in v]
        for k, v in groups.items()
    }
    rows = []
    for label, runs in groups.items():
        spf = [np.asarray(r["samples_per_fidelity"]) for r in runs]
        rows.append(
            {
                "chain": _label(env_id),
                "learner": row_name(label),
                "seeds": str(len(runs)),
                "real samples": mean_std([int(s[-1]) for s in spf], 0),
                "simulator samples": mean_std([int(s[:-1].sum()) for s in spf], 0),
                "total cost": mean_std([float(s @ costs) for s in spf], 0),
                "real samples to the level": mean_std([n for n, _ in reached[label]], 0)
                + censored_note(reached[label]),
                "final level": mean_std([_final(r, b) for r in runs], 2),
                "wall-clock (s)": mean_std([r["wall_time"] for r in runs], 1),
            }
        )
    ratios = []
    key = f"{_label(env_id)}: {mf_label}"
    if key in reached and np.isfinite(target):
        baselines = [k for k in reached if k != key]

        def rank(k: str) -> tuple[int, float]:
            return (-sum(ok for _, ok in reached[k]), float(np.mean([n for n, _ in reached[k]])))

        # the best baseline reached the level in some run (among runs that all miss it, the
        # one that took the fewest samples is not the best, only the shortest)
        reaching = [k for k in baselines if any(ok for _, ok in reached[k])]
        best_baseline = min(reaching, key=rank, default=None)
        num = [n for n, _ in reached[key]]
        missed = sum(not ok for _, ok in reached[key])
        for k in sorted(baselines, key=rank):
            den = [n for n, _ in reached[k]]
            paired = len(num) == len(den)
            ratio, low, high = bootstrap_ratio(num, den, paired=paired)
            other = sum(not ok for _, ok in reached[k])
            bound = {(True, False): "≥ ", (False, True): "≤ ", (True, True): "unbounded: "}
            prefix = bound.get((missed > 0, other > 0), "")
            never_up = not any(num) and missed == len(num)  # no real sample, no level
            ratios.append(
                {
                    "chain": _label(env_id),
                    "learner": mf_label,
                    "baseline": row_name(k) + (" (best)" if k == best_baseline else ""),
                    "ratio of real samples to the level": "n/a: no real sample in any run"
                    if never_up
                    else prefix + fmt(ratio, 2),
                    "95% CI (seeds resampled)": "n/a"
                    if never_up
                    else f"[{fmt(low, 2)}, {fmt(high, 2)}]",
                    "runs that never reached it (learner, baseline)": f"{missed}, {other}",
                }
            )
    return rows, ratios, target, start


def _analyse(
    results: Sequence[Result],
    out: Path,
    budgets: dict[str, DeepBudget],
    mf_label: str,
    title: str,
    name: str,
) -> list[str]:
    by_chain: dict[str, list[Result]] = {}
    for r in results:
        by_chain.setdefault(r["trial"]["env_id"], []).append(r)
    ncols = min(max(len(by_chain), 1), 2)  # two panels a row keeps the PNG under 150 KB
    fig, axes = subplots(ncols, -(-max(len(by_chain), 1) // ncols), width=3.4, height=2.6)
    all_rows: list[dict[str, str]] = []
    all_ratios: list[dict[str, str]] = []
    curves: list[dict[str, Any]] = []
    notes: list[str] = []
    for ax, (env_id, rs) in zip(axes.flat, by_chain.items(), strict=False):
        b = _budget_of(env_id, rs, budgets)
        rows, ratios, target, start = _chain_tables(env_id, rs, b, mf_label)
        all_rows += rows
        all_ratios += ratios
        what = (
            f"running reward per real sample over {b.window} samples"
            if b.measure == "reward"
            else f"greedy return at the top, running mean of {b.window} evaluations"
        )
        notes.append(
            f"**{_label(env_id)}**: level {fmt(target, 2)} ({what}; the runs start at "
            f"{fmt(start, 2)} on average)."
            if np.isfinite(target)
            else f"**{_label(env_id)}**: no row ends above where the runs start ({what}): "
            "nothing was learned within the budget, no level and no ratio."
        )
        for label, runs in by_label(rs).items():
            series = [_level_series(r, b) for r in runs]
            grid = np.linspace(0, max(float(s[0][-1]) if len(s[0]) else 0 for s in series), 100)
            ys = np.asarray(
                [
                    np.interp(grid, x, y, left=np.nan, right=np.nan)
                    if len(x)
                    else np.full_like(grid, np.nan)
                    for x, y in series
                ]
            )
            style = {"color": "k", "lw": 2.0} if row_name(label) == mf_label else {}
            shaded(ax, grid, ys, row_name(label), **style)
            for r, (x, y) in zip(runs, series, strict=True):
                every = max(1, len(x) // 100)
                curves += [
                    {
                        "chain": _label(env_id),
                        "learner": row_name(label),
                        "seed": r["trial"]["seed"],
                        "real_samples": float(x[i]),
                        "level": float(y[i]),
                    }
                    for i in range(0, len(x), every)
                ]
        if np.isfinite(target):
            ax.axhline(target, color="k", lw=0.8, ls=":", label="level")
        ax.set_title(_label(env_id))
        ax.set_xlabel("real (top-level) samples")
        ax.set_ylabel(what, fontsize=6)
        ax.legend(fontsize=5)
    save(fig, out / f"{name}.png")
    write_csv(out / f"{name}.csv", curves)
    write_csv(out / "ratios.csv", all_ratios, RATIO_COLUMNS)
    notes += [
        "## Real samples to the level against each baseline",
        markdown_table(all_ratios),
        "Ratio: the learner's mean real samples to the level over the baseline's (below 1: "
        "fewer); the best baseline reaches the level in the most runs and, among those, needs "
        "the fewest samples. A run that never reaches the level counts all its real samples: "
        "'≥' when some of the learner's runs never do, '≤' when some of the baseline's do. "
        "Percentile bootstrap, 10 000 replicates, paired over seeds.",
    ]
    return write_summary(
        out, title, all_rows, notes, [f"{name}.png"], [f"{name}.csv", "ratios.csv"]
    )


def _budget_of(env_id: str, rs: list[Result], budgets: dict[str, DeepBudget]) -> DeepBudget:
    """The budget the trials ran with: ``budgets``' or, when Direct's budget says so, the
    smoke budget."""
    for table in (budgets, _SMOKE, _SAC_SMOKE):
        b = table.get(env_id)
        direct = [r for r in rs if r["trial"]["learner"] == "direct"]
        if b is not None and all(r["trial"]["steps"] == b.real for r in direct):
            return b
    return budgets[env_id]


def _deep_analyse(results: Sequence[Result], out: Path) -> list[str]:
    return _analyse(
        results,
        out,
        BUDGETS,
        "MF-DQN",
        "deep: MF-DQN against Direct, Frozen, Transferred and AgentSwitching DQN",
        "deep",
    )


# ---------------------------------------------------------------------- MF-SAC (Box actions)
def run_reward_trial(trial: Trial) -> Result:
    """Run one trial measuring the reward of every real sample only (no greedy evaluation,
    which Box actions do not pass yet): what ``run_trial`` returns, with an empty ``curve``.

    Learning stops at ``trial.steps`` (the learner's own count) or ``trial.top_steps`` real
    samples.
    """
    import gymnasium as gym
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    import mf_gym  # noqa: F401
    from mfrl_bench.trials import TopRewards, build_learner

    torch.set_num_threads(1)
    env = TopRewards(gym.make(trial.env_id, **trial.env_kwargs))
    chain = env.unwrapped
    top = chain.n_fidelities - 1  # type: ignore[attr-defined]

    class _TopCap(BaseCallback):
        def _on_step(self) -> bool:
            cap = trial.top_steps
            return cap is None or int(chain.samples_per_fidelity[top]) < cap  # type: ignore[attr-defined]

    model = build_learner(trial, env)
    start = time.perf_counter()
    model.learn(trial.steps, callback=_TopCap())
    wall = time.perf_counter() - start
    return {
        "trial": asdict(trial),
        "curve": {"top": np.zeros(0), "greedy_return": np.zeros(0)},
        "top_rewards": np.asarray(env.rewards, dtype=np.float64),
        "level_rewards": [np.asarray(x, dtype=np.float64) for x in env.level_rewards],
        "switches": [],
        "samples_per_fidelity": np.asarray(chain.samples_per_fidelity, dtype=np.int64),  # type: ignore[attr-defined]
        "wall_time": wall,
    }


def reproduce_sac(seeds: int, out: Path, smoke: bool = False) -> list[str]:
    """MF-SAC against Direct / Frozen / Transferred / AgentSwitching SAC (PendulumMF); results
    cached under ``out/trials`` as ``mfrl reproduce`` caches them."""
    from tqdm.auto import tqdm

    from mfrl_bench.backends import (
        check_no_legacy_results,
        load_result,
        result_path,
        store_result,
    )

    check_no_legacy_results(out)
    budgets = _SAC_SMOKE if smoke else SAC_BUDGETS
    trials = _trials(budgets, "sac", list(range(seeds)), "deep-sac", smoke)
    results = []
    for t in tqdm(trials, desc="deep-sac runs", unit="run"):
        path = result_path(out, t)
        if path.exists():
            results.append(load_result(path))
            continue
        r = run_reward_trial(t)
        store_result(path, r)
        results.append(r)
    return _analyse(
        results,
        out,
        budgets,
        "MF-SAC",
        "deep-sac: MF-SAC against Direct, Frozen, Transferred and AgentSwitching SAC",
        "deep_sac",
    )


#: The experiments of this module, in ``mfrl list`` order.
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "deep",
        "MF-DQN vs Direct/Frozen/Transferred/AgentSwitching DQN: real samples to a level "
        "(Highway, LaserNav, AcrobotMF, MountainCarMF)",
        _deep_trials,
        _deep_analyse,
        5,
    ),
)


def _main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="MF-SAC against the SAC baselines (PendulumMF)")
    parser.add_argument("what", choices=["sac"])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--out", default="results/deep-sac")
    parser.add_argument("--smoke", action="store_true")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files = reproduce_sac(args.seeds, out, args.smoke)
    print((out / "summary.md").read_text())
    print(f"wrote {', '.join(str(out / f) for f in files)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
