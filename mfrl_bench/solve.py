"""Solve budgets (issue 27): real samples until a learner *solves* a standard task, ``solve``.

Every task of `mf_gym.solve.SOLVE_TASKS` (CartPole, Acrobot, MountainCar, LunarLander,
Pendulum, MuJoCo's InvertedPendulum) runs as three chains of ``mf_gym/Solve-v0``: a cheap
level with the task's physics at 0.5 of the top's (``mild``), at 0.1 (``strong``), and both
below the task (``three``). The top is the unchanged task.

**Learners.** Direct: the SB3 algorithm (DQN for discrete actions, SAC for ``Box``) with
rl-baselines3-zoo's tuned hyperparameters and budget (``n_timesteps``) for the task, read from
the ``rl_zoo3`` package's own files (`zoo_settings`; ``policy_kwargs`` parsed as the zoo's
string is written). Direct learns at the top only, so one Direct row per task serves all three
chains. Frozen and Transferred: the same algorithm and settings, ``n_timesteps`` samples at the
lowest level first. MF-DQN / MF-SAC: their defaults, with the zoo's network, optimiser and
discount where they take them (:data:`SHARED`: ``net_arch``, ``learning_rate``,
``batch_size``, ``gamma``, and SAC's ``tau``), a budget of twice ``n_timesteps`` over all
levels and at most ``n_timesteps`` real samples. Where the zoo has no entry (SAC on
InvertedPendulum-v5) the task says what it uses and why (:data:`SOLVE_SPECS`).

**Target.** The task's Gymnasium ``reward_threshold`` (Pendulum has none: -200, the score
SB3's and the zoo's benchmarks call solved); a run solves the task at the first of
:data:`HOLD` consecutive greedy evaluations (the mean return of :data:`EVAL_EPISODES`
deterministic episodes at the top, every ``n_timesteps / 40`` samples over all levels, not
counted) that all reach it, and stops there (`mfrl_bench.spec.hold_extra`).
Its real samples to the target are the top-level samples at that evaluation; a run that never
gets there is *censored*: it counts every real sample it took (a lower bound) and the table
says how many were.
"""

from __future__ import annotations

import ast
import inspect
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mfrl_bench.grid import Row, trial_grid
from mfrl_bench.plotting import save, subplots, write_csv, write_summary
from mfrl_bench.registry import INNER_DEFAULTS
from mfrl_bench.spec import Experiment, Trial, hold_extra, parse_hold
from mfrl_bench.tables import Result, bootstrap_ratio, fmt, markdown_table

__all__ = [
    "EVAL_EPISODES",
    "EXPERIMENTS",
    "HOLD",
    "SHARED",
    "SOLVE_SPECS",
    "SolveSpec",
    "solve_trials",
    "to_target",
    "zoo_settings",
]

CHAIN = "mf_gym/Solve-v0"
#: Deterministic episodes per greedy evaluation, and consecutive evaluations at the target.
EVAL_EPISODES, HOLD = 10, 2
#: Evaluations over a Direct run's budget (the evaluation interval is the budget over this).
EVALS_PER_BUDGET = 40
#: The zoo settings the multi-fidelity learners take (their network, optimiser and discount);
#: the rest (exploration, replay, update schedule, ensemble) are their own defaults.
SHARED = {
    "dqn": ("net_arch", "learning_rate", "batch_size", "gamma"),
    "sac": ("net_arch", "learning_rate", "batch_size", "gamma", "tau"),
}
_INNER = {"dqn": "dqn", "sac": "sb3-sac"}
_MF = {"dqn": "MF-DQN", "sac": "MF-SAC"}
#: Zoo keys that are not the algorithm's arguments.
_ZOO_META = ("n_timesteps", "policy")
#: Zoo keys that ask for something a chain's run does not do (wrappers, several envs).
_ZOO_UNSUPPORTED = ("normalize", "n_envs", "frame_stack", "env_wrapper", "callback")
_ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU")


@dataclass(frozen=True)
class SolveSpec:
    """How one task is run.

    Attributes:
        family: ``"dqn"`` or ``"sac"``.
        zoo_id: The task's key in the zoo's hyperparameter file (``None``: no entry).
        target: The solved threshold (``None``: the Gymnasium spec's ``reward_threshold``).
        target_note: Where the target comes from.
        budget: ``n_timesteps`` where the zoo has no entry.
        settings: The algorithm's settings where the zoo has no entry.
        note: Why, where the zoo has no entry.
        seeds: At most this many seeds (3 where a run is estimated at over 15 CPU minutes).
    """

    family: str
    zoo_id: str | None
    target: float | None = None
    target_note: str = "Gymnasium's reward_threshold"
    budget: int = 0
    settings: dict[str, Any] = field(default_factory=dict)
    note: str = ""
    seeds: int = 5


#: The tasks, by `mf_gym.solve.SOLVE_TASKS` name, in the order they run.
SOLVE_SPECS: dict[str, SolveSpec] = {
    "CartPole": SolveSpec("dqn", "CartPole-v1"),
    "Pendulum": SolveSpec(
        "sac", "Pendulum-v1", -200.0, "no reward_threshold: -200, SB3's solved score"
    ),
    "InvertedPendulum": SolveSpec(
        "sac",
        None,
        budget=20_000,
        note="the zoo's sac.yml has no InvertedPendulum entry (only PyBullet's): SB3's SAC "
        "defaults, 2e4 samples (SAC holds 1000 there after about 1e4)",
    ),
    "Acrobot": SolveSpec("dqn", "Acrobot-v1", seeds=3),
    "MountainCar": SolveSpec("dqn", "MountainCar-v0", seeds=3),
    "LunarLander": SolveSpec("dqn", "LunarLander-v3", seeds=3),
}
_CHAINS = ("mild", "strong", "three")


def _policy_kwargs(text: str) -> dict[str, Any]:
    """The zoo's ``policy_kwargs`` string (``"dict(net_arch=[256, 256])"``) as a dict, read as
    a literal (the zoo ``eval``s it): activation functions (``nn.ReLU``) by their name.

    Example:
        >>> _policy_kwargs("dict(log_std_init=-3.67, net_arch=[64, 64], activation_fn=nn.ReLU)")
        {'log_std_init': -3.67, 'net_arch': [64, 64], 'activation_fn': 'ReLU'}
    """
    call = ast.parse(text.strip(), mode="eval").body
    if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and not call.args):
        raise ValueError(f"unsupported zoo policy_kwargs {text!r}: expected dict(key=value, ...)")
    out: dict[str, Any] = {}
    for kw in call.keywords:
        if isinstance(kw.value, ast.Attribute) and kw.value.attr in _ACTIVATIONS:
            out[str(kw.arg)] = kw.value.attr
        else:
            out[str(kw.arg)] = ast.literal_eval(kw.value)
    return out


def _sb3_defaults(family: str, keys: Sequence[str]) -> dict[str, Any]:
    """SB3's own defaults of ``keys`` for ``family``'s class."""
    import stable_baselines3 as sb3

    params = inspect.signature(getattr(sb3, family.upper()).__init__).parameters
    return {k: params[k].default for k in keys if k in params}


def zoo_settings(family: str, zoo_id: str) -> tuple[int, dict[str, Any]]:
    """``(n_timesteps, settings)`` of ``zoo_id`` in rl-baselines3-zoo's ``<family>.yml``, read
    from the installed ``rl_zoo3`` package; the settings are the algorithm's keyword arguments
    (``policy_kwargs`` parsed, activations by name).

    Raises:
        KeyError: When the zoo has no such entry.
        ValueError: For settings a run on a chain cannot take (a schedule, wrappers, several
            environments).
    """
    import importlib.resources

    import yaml

    text = (importlib.resources.files("rl_zoo3") / "hyperparams" / f"{family}.yml").read_text()
    entry = yaml.safe_load(text).get(zoo_id)
    if entry is None:
        raise KeyError(f"rl_zoo3's {family}.yml has no entry {zoo_id!r}")
    bad = [k for k in entry if k in _ZOO_UNSUPPORTED]
    bad += [k for k, v in entry.items() if isinstance(v, str) and v.startswith("lin_")]
    if bad:
        raise ValueError(f"{family} on {zoo_id}: zoo settings {bad} are not supported here")
    settings = {k: v for k, v in entry.items() if k not in _ZOO_META}
    if "policy_kwargs" in settings:
        settings["policy_kwargs"] = _policy_kwargs(str(settings["policy_kwargs"]))
    for key in ("buffer_size", "learning_starts", "train_freq", "gradient_steps", "batch_size"):
        if isinstance(settings.get(key), float):
            settings[key] = int(settings[key])
    return int(entry["n_timesteps"]), settings


def _task_settings(name: str) -> tuple[int, dict[str, Any]]:
    spec = SOLVE_SPECS[name]
    if spec.zoo_id is None:
        return spec.budget, dict(spec.settings)
    return zoo_settings(spec.family, spec.zoo_id)


def target_of(name: str) -> float:
    """The solved threshold of task ``name``."""
    import gymnasium as gym

    from mf_gym.solve import SOLVE_TASKS

    spec = SOLVE_SPECS[name]
    if spec.target is not None:
        return spec.target
    threshold = gym.spec(SOLVE_TASKS[name].env_id).reward_threshold
    assert threshold is not None, name
    return float(threshold)


def _mf_params(family: str, settings: dict[str, Any]) -> dict[str, Any]:
    """The zoo settings a multi-fidelity learner shares (:data:`SHARED`)."""
    flat = {**settings, **settings.get("policy_kwargs", {})}
    return {k: flat[k] for k in SHARED[family] if k in flat}


def _rows(name: str, smoke: bool) -> list[tuple[str, str, str, int, dict[str, Any], int | None]]:
    """``(chain, label, learner, steps, params, top_steps)`` of task ``name``'s rows."""
    spec = SOLVE_SPECS[name]
    n, settings = _task_settings(name)
    if smoke:  # seconds: small networks and buffers, a few dozen samples
        small = {"learning_starts": 10, "buffer_size": 1_000, "policy_kwargs": {"net_arch": [32]}}
        n, settings = 60, {**settings, **small}
    inner = _INNER[spec.family]
    # the registry's short-budget defaults of an inner learner stand under the zoo's settings:
    # where the zoo leaves one out, SB3's own default (what the zoo runs) replaces it
    own = INNER_DEFAULTS.get(inner, {})
    base = {"learner": inner, **_sb3_defaults(spec.family, [k for k in own if k not in settings])}
    base.update(settings)
    rows: list[tuple[str, str, str, int, dict[str, Any], int | None]] = []
    rows.append(("mild", "Direct", "direct", n, base, None))
    for chain in _CHAINS[:1] if smoke else _CHAINS:
        for kind in ("frozen", "transferred"):
            rows.append((chain, kind.title(), kind, n, {**base, "sim_samples": n}, None))
        mf = _MF[spec.family]
        rows.append((chain, mf, mf.lower(), 2 * n, _mf_params(spec.family, settings), n))
    return rows


def solve_trials(
    seeds: Sequence[int],
    smoke: bool = False,
    tasks: Sequence[str] | None = None,
    chains: Sequence[str] | None = None,
    learners: Sequence[str] | None = None,
) -> list[Trial]:
    """The benchmark's trials, or those of some ``tasks`` / ``chains`` / ``learners`` (labels:
    ``"Direct"``, ``"Frozen"``, ``"Transferred"``, ``"MF-DQN"``, ``"MF-SAC"``); Direct runs on
    the ``mild`` chain and serves every chain of its task. ``smoke``: CartPole's mild chain, 60
    real samples, one-episode evaluations of at most 20 steps."""
    names = ["CartPole"] if smoke else list(tasks or SOLVE_SPECS)
    rows = []
    for name in names:
        n, _ = _task_settings(name)
        evaluation = {
            "eval_every": 20 if smoke else max(n // EVALS_PER_BUDGET, 1),
            "eval_episodes": 1 if smoke else EVAL_EPISODES,
            "eval_max_steps": 20 if smoke else None,
            "extras": (hold_extra(target_of(name), HOLD),),
        }
        for chain, label, learner, steps, params, top in _rows(name, smoke):
            if (chains and label != "Direct" and chain not in chains) or (
                learners and label not in learners
            ):
                continue
            settings = {"env_kwargs": {"task": name, "chain": chain}, "top_steps": top}
            rows.append(
                Row(
                    learner,
                    CHAIN,
                    steps,
                    f"{name} {chain}: {label}",
                    params,
                    {**settings, **evaluation},
                    seeds=SOLVE_SPECS[name].seeds,
                )
            )
    return trial_grid("solve", rows, seeds)


def _experiment_trials(seeds: Sequence[int], smoke: bool) -> list[Trial]:
    return solve_trials(seeds, smoke)


# ---------------------------------------------------------------------- analysis


def to_target(r: Result, costs: np.ndarray) -> tuple[float, float, float, bool]:
    """``(real samples, cheap samples, total cost, solved)`` at the first of the run's hold
    checks that all reached its target (a censored run: at its end).

    Example:
        >>> curve = {"top": [0, 10, 20, 30], "greedy_return": [0.0, 9.0, 10.0, 10.0],
        ...          "samples": [[0, 0], [50, 10], [50, 20], [50, 30]]}
        >>> r = {"curve": curve, "trial": {"extras": [hold_extra(10.0, 2)]}}
        >>> to_target(r, np.array([1.0, 100.0]))
        (20.0, 50.0, 2050.0, True)
    """
    hold = parse_hold(tuple(r["trial"]["extras"]))
    assert hold is not None, "a solve trial holds its target"
    target, checks = hold
    top = np.asarray(r["curve"]["top"], dtype=np.float64)
    greedy = np.asarray(r["curve"]["greedy_return"], dtype=np.float64)
    samples = np.asarray(r["curve"]["samples"], dtype=np.float64).reshape(len(top), -1)
    ok = greedy >= target
    held = [i for i in range(len(ok) - checks + 1) if ok[i : i + checks].all()]
    i = held[0] if held else len(top) - 1
    return float(top[i]), float(samples[i, :-1].sum()), float(samples[i] @ costs), bool(held)


def _mean_ci(values: Sequence[float], n_boot: int = 10_000, seed: int = 0) -> tuple[float, ...]:
    """Mean and 95 % percentile bootstrap interval over seeds."""
    v = np.asarray(values, dtype=np.float64)
    means = v[np.random.default_rng(seed).integers(v.size, size=(n_boot, v.size))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return float(v.mean()), float(low), float(high)


def _group(results: Sequence[Result]) -> dict[tuple[str, str], dict[str, list[Result]]]:
    """Results by ``(task, chain)`` and learner; Direct's runs under every chain of its task."""
    out: dict[tuple[str, str], dict[str, list[Result]]] = {}
    direct: dict[str, list[Result]] = {}
    for r in results:
        kw = r["trial"]["env_kwargs"]
        learner = str(r["trial"]["label"]).split(": ", 1)[1]
        if learner == "Direct":
            direct.setdefault(kw["task"], []).append(r)
        else:
            out.setdefault((kw["task"], kw["chain"]), {}).setdefault(learner, []).append(r)
    for task, rs in direct.items():
        keys = [k for k in out if k[0] == task] or [(task, "mild")]
        for key in keys:
            out[key] = {"Direct": rs, **out.get(key, {})}
    order = {t: i for i, t in enumerate(SOLVE_SPECS)}
    return dict(sorted(out.items(), key=lambda kv: (order.get(kv[0][0], 99), kv[0][1])))


def _cpu(r: Result) -> float:
    """A run's CPU seconds (its wall-clock where an older result has no CPU time)."""
    return float(r["cpu_time"] if "cpu_time" in r else r["wall_time"])


def _runs(rs: list[Result], costs: np.ndarray) -> list[tuple[float, float, float, bool]]:
    return [to_target(r, costs) for r in rs]


def _row(
    task: str, chain: str, learner: str, rs: list[Result], costs: np.ndarray
) -> dict[str, Any]:
    runs = _runs(rs, costs)
    real, low, high = _mean_ci([x[0] for x in runs])
    solved = sum(x[3] for x in runs)
    cpu = [_cpu(r) for r in rs]
    return {
        "task": task,
        "chain": chain,
        "learner": learner,
        "seeds": str(len(rs)),
        "solved": f"{solved}/{len(rs)}",
        "real samples to target": fmt(real, 0) + ("" if solved == len(rs) else " (censored: ≥)"),
        "95% CI": f"[{fmt(low, 0)}, {fmt(high, 0)}]",
        "cheap samples": fmt(float(np.mean([x[1] for x in runs])), 0),
        "total cost": fmt(float(np.mean([x[2] for x in runs])), 0),
        "CPU min per run": fmt(float(np.mean(cpu)) / 60.0, 1),
        "_real": real,
        "_ci": (low, high),
        "_censored": solved < len(rs),
    }


def _ratio(num: list[Result], den: list[Result], costs: np.ndarray) -> str:
    """Real samples to the target, ``num``'s runs over ``den``'s, with a 95 % CI: paired by
    seed over the seeds both have, else resampled apart; a censored side makes it a bound."""
    by_seed = [{int(r["trial"]["seed"]): to_target(r, costs) for r in rs} for rs in (num, den)]
    common = sorted(set(by_seed[0]) & set(by_seed[1]))
    if common:
        sides = [[side[s] for s in common] for side in by_seed]
    else:
        sides = [list(side.values()) for side in by_seed]
    ratio, low, high = bootstrap_ratio(
        [x[0] for x in sides[0]], [x[0] for x in sides[1]], paired=bool(common)
    )
    censored = (not all(x[3] for x in sides[0]), not all(x[3] for x in sides[1]))
    prefix = {(True, False): "≥ ", (False, True): "≤ ", (True, True): "? "}.get(censored, "")
    paired = f"{len(common)} seeds paired" if common else "unpaired"
    return f"{prefix}{fmt(ratio, 2)} [{fmt(low, 2)}, {fmt(high, 2)}] ({paired})"


def _figure(rows: list[dict[str, Any]], out: Path) -> None:
    """Per task, real samples to the target per chain and learner, ranked, with 95 % CIs;
    hollow markers: censored (a lower bound)."""
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    fig, axes = subplots(1, len(tasks), width=6.0, height=2.6)
    for ax, task in zip(axes[:, 0], tasks, strict=True):
        mine = sorted(
            (r for r in rows if r["task"] == task), key=lambda r: r["_real"], reverse=True
        )
        y = np.arange(len(mine))
        for yi, r in zip(y, mine, strict=True):
            low, high = r["_ci"]
            colour = "tab:blue" if r["learner"].startswith("MF-") else "tab:grey"
            if r["learner"] == "Direct":
                colour = "k"
            ax.errorbar(
                r["_real"],
                yi,
                xerr=[[r["_real"] - low], [high - r["_real"]]],
                fmt="o",
                color=colour,
                mfc="white" if r["_censored"] else colour,
                capsize=2,
            )
        ax.set_yticks(y, [f"{r['learner']} ({r['chain']})" for r in mine], fontsize=6)
        ax.set_title(f"{task}: real samples to {fmt(target_of(task), 0)}", fontsize=8)
        ax.set_xlim(left=0.0)
    axes[-1, 0].set_xlabel("real (top-level) samples to the target, mean and 95% CI")
    save(fig, out / "solve.png")


def _analyse(results: Sequence[Result], out: Path) -> list[str]:
    import gymnasium as gym

    import mf_gym  # noqa: F401  (registers the chain)

    rows, ratios, runs_csv = [], [], []
    for (task, chain), groups in _group(results).items():
        env = gym.make(CHAIN, task=task, chain=chain)
        chain_env: Any = env.unwrapped
        costs = np.asarray(chain_env.costs, dtype=np.float64)
        env.close()
        for learner, rs in groups.items():
            rows.append(_row(task, chain, learner, rs, costs))
            for r, x in zip(rs, _runs(rs, costs), strict=True):
                runs_csv.append(
                    {
                        "task": task,
                        "chain": chain,
                        "learner": learner,
                        "seed": r["trial"]["seed"],
                        "real_samples_to_target": x[0],
                        "cheap_samples": x[1],
                        "total_cost": x[2],
                        "solved": x[3],
                        "cpu_s": _cpu(r),
                    }
                )
        for learner in groups:
            if learner == "Direct":
                continue
            ratios.append(
                {
                    "task": task,
                    "chain": chain,
                    "learner": learner,
                    "real samples / Direct's [95% CI]": _ratio(
                        groups[learner], groups["Direct"], costs
                    )
                    if "Direct" in groups
                    else "n/a",
                    "real samples / Transferred's [95% CI]": _ratio(
                        groups[learner], groups["Transferred"], costs
                    )
                    if "Transferred" in groups and learner != "Transferred"
                    else "n/a",
                }
            )
    _figure(rows, out)
    table = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
    write_csv(out / "ratios.csv", ratios)
    write_csv(out / "runs.csv", runs_csv)
    cpu = sum(_cpu(r) for r in results) / 3600.0
    notes = [
        f"CPU time of these {len(results)} runs: {cpu:.2f} h. A run solves its task at the first "
        f"of {HOLD} consecutive greedy evaluations ({EVAL_EPISODES} deterministic episodes at "
        "the top) at the target; censored runs count every real sample they took (≥). CIs: "
        "95 % percentile bootstraps over seeds (ratios paired by seed).",
        markdown_table(ratios) if ratios else "",
    ]
    return write_summary(
        out,
        "solve: real samples to the solved threshold",
        table,
        notes,
        ["solve.png"],
        ["ratios.csv", "runs.csv"],
    )


#: The experiments of this module, in ``mfrl list`` order.
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "solve",
        "solve budgets (issue 27): zoo-tuned Direct / Frozen / Transferred DQN or SAC and "
        "MF-DQN / MF-SAC on CartPole, Acrobot, MountainCar, LunarLander, Pendulum and "
        "InvertedPendulum under mild, strong and 3-level gravity / mass shifts: real samples "
        "to the task's solved threshold",
        _experiment_trials,
        _analyse,
        5,
    ),
)
