"""Sparse GPs on the 180-beam laser chain: how much faster, how much less accurate.

With 180 beams every GP input has 181 dimensions and a long run gathers thousands of samples, so
an exact GP (O(n²) per added sample, O(n) memory per query point) grows slow. A sparse GP
(:class:`~mf_agents.gp.SparseGP`, SGPR / VFE) conditions on inducing points: a budget of a
fraction of the data (the paper uses 5 %, 15 % and 25 %), grown one point at a time from the
worst-covered samples, so a step costs O(u² + u·m) with ``u`` inducing points and ``m``
registered query points.

Part 1 collects transitions of ``mf_gym/LaserNav180-v0`` with a random policy at the two cheaper
levels, then adds them one by one, as a learner would, to an :class:`~mf_agents.gp.ExactGP` and
to sparse GPs with 5 / 15 / 25 % inducing points, regressing the one-step reward (the sum of the
next readings) on (readings, action). It prints the wall-clock time and the RMSE on held-out
transitions of each.

Part 2 trains GPQ-MFRL itself on the chain with exact and sparse Q functions
(``inducing_fraction``) for a short budget and prints the time each took.

Part 3 (``--long N``) is one long GPQ-MFRL run with sparse GPs until ``N`` real (top-level) samples
or ``--cpu-budget`` CPU seconds, whichever comes first. It takes GPQ-MFRL's long-run options (passed
on to each level's :class:`~mf_agents.model_free.qmodel.QFunctionGP`): ``factored`` (always, unless
``--query-set``), ``--max-inducing`` and ``--retrain-every``. Every ``--chunk`` samples it prints
(and with ``--log`` appends as a JSON line) the samples per level, CPU and wall seconds, CPU ms per
sample over the chunk, inducing points, peak memory and the mean reward of the real samples of the
chunk; every ``--eval-every`` real samples also the greedy return of a ``--eval-steps`` step episode
at the top level (not counted as samples).

Run::

    python examples/sparse_lasernav180.py --samples 1000 --steps 300
    python examples/sparse_lasernav180.py --samples 0 --steps 0 --long 20000 --chunk 1000
    (add --cpu-budget 20000 --max-inducing 1000 --retrain-every 10 --log long.jsonl)
    python examples/sparse_lasernav180.py --smoke     # seconds
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import mf_gym
from mf_agents.baselines import PinnedFidelity
from mf_agents.gp import ExactGP, SEKernel, SparseGP

FRACTIONS = (0.05, 0.15, 0.25)


def collect(
    n: int, seed: int = 0, levels: tuple[int, ...] = (0, 1)
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Random-policy transitions of LaserNav180, spread over ``levels``.

    Returns:
        Inputs ``(n, 181)`` (the 180 readings, then the action index) and targets ``(n,)``
        (the reward of the step).
    """
    env = gym.make("mf_gym/LaserNav180-v0")
    chain = env.unwrapped
    assert isinstance(chain, mf_gym.MultiFidelityEnv)
    rng = np.random.default_rng(seed)
    X, y = [], []
    episodes, done = 0, True
    for _ in range(n):
        if done:
            level = levels[episodes % len(levels)]
            obs, _ = env.reset(seed=seed + episodes, options={"fidelity": level})
            episodes += 1
        action = int(rng.integers(env.action_space.n))  # type: ignore[attr-defined]
        next_obs, reward, terminated, truncated, _ = env.step(action)
        X.append(np.append(np.asarray(obs, dtype=np.float64), action))
        y.append(float(reward))
        obs, done = next_obs, terminated or truncated
    env.close()
    return np.asarray(X), np.asarray(y)


def make_kernel(X: NDArray[np.float64], y: NDArray[np.float64]) -> SEKernel:
    """An SE kernel set from the data: median-distance length scale, target variance."""
    sub = X[: min(len(X), 300)]
    d2 = ((sub[:, None, :] - sub[None, :, :]) ** 2).sum(-1)
    lengthscale = float(np.sqrt(np.median(d2[d2 > 0]))) if np.any(d2 > 0) else 1.0
    var = float(np.var(y)) or 1.0
    return SEKernel(lengthscale, var, 0.01 * var)


def online_fit(gp: ExactGP | SparseGP, X: NDArray[np.float64], y: NDArray[np.float64]) -> float:
    """Add the samples one at a time; returns the seconds it took."""
    start = time.perf_counter()
    for x_i, y_i in zip(X, y, strict=True):
        gp.add(x_i, y_i)
    return time.perf_counter() - start


def compare_regression(n_train: int, n_test: int, seed: int = 0) -> dict[str, tuple[float, float]]:
    """Part 1: exact vs sparse GPs on the same transitions.

    Returns:
        ``{name: (seconds, rmse)}``.
    """
    X, y = collect(n_train + n_test, seed=seed)
    perm = np.random.default_rng(seed).permutation(len(X))
    X, y = X[perm], y[perm]
    Xtr, ytr, Xte, yte = X[:n_train], y[:n_train], X[n_train:], y[n_train:]
    kernel = make_kernel(Xtr, ytr)
    d = X.shape[1]
    models: dict[str, ExactGP | SparseGP] = {"exact": ExactGP(d, 1, kernel, mean="constant")}
    for f in FRACTIONS:
        models[f"sparse {f:.0%}"] = SparseGP(d, 1, kernel, inducing_fraction=f, mean="constant")
    results = {}
    print(f"Part 1: {n_train} samples added one by one, {n_test} held out, inputs of dim {d}")
    print(f"  {'GP':<12}{'seconds':>10}{'RMSE':>10}")
    print(f"  {'mean only':<12}{'':>10}{float(np.sqrt(np.mean((yte - ytr.mean()) ** 2))):>10.2f}")
    for name, gp in models.items():
        seconds = online_fit(gp, Xtr, ytr)
        mean, _ = gp.predict(Xte)
        rmse = float(np.sqrt(np.mean((mean[:, 0] - yte) ** 2)))
        results[name] = (seconds, rmse)
        print(f"  {name:<12}{seconds:>10.2f}{rmse:>10.2f}")
    return results


def compare_learners(steps: int, seed: int = 0) -> dict[str, float]:
    """Part 2: GPQ-MFRL with exact and sparse Q functions; returns seconds per variant."""
    try:
        from mf_agents.model_free import GPQMFRL
    except ImportError:  # pragma: no cover - the model-free learners are optional here
        print("Part 2 skipped: mf_agents.model_free is not available")
        return {}
    print(f"Part 2: GPQ-MFRL on mf_gym/LaserNav180-v0, {steps} samples")
    results = {}
    for fraction in (None, 0.15):
        name = "exact" if fraction is None else f"sparse {fraction:.0%}"
        model = GPQMFRL(gym.make("mf_gym/LaserNav180-v0"), inducing_fraction=fraction, seed=seed)
        start = time.perf_counter()
        model.learn(total_timesteps=steps)
        results[name] = time.perf_counter() - start
        print(
            f"  {name:<12}{results[name]:>8.2f} s, "
            f"samples per level {model.samples_per_fidelity.tolist()}"
        )
    return results


def _inducing(q: Any) -> int:
    return int(q.gp.num_inducing)


def greedy_return(model: Any, seed: int, max_steps: int) -> tuple[float, int]:
    """The greedy policy's return on a separate copy of the chain pinned at the top level
    (those samples are not counted), at most ``max_steps`` steps; returns (return, steps)."""
    env = PinnedFidelity(gym.make("mf_gym/LaserNav180-v0"), model.top)
    obs, _ = env.reset(seed=seed + 10_000)
    total, t = 0.0, 0
    while t < max_steps:
        action, _ = model.predict(obs, deterministic=True)
        obs, r, term, trunc, _ = env.step(int(np.asarray(action)))
        total, t = total + float(r), t + 1
        if term or trunc:
            break
    env.close()
    return total, t


def long_run(
    real_samples: int,
    chunk: int,
    cpu_budget: float,
    seed: int = 0,
    fraction: float = 0.05,
    max_inducing: int | None = None,
    retrain_every: int = 1,
    factored: bool = True,
    eval_every: int = 2000,
    eval_steps: int = 100,
    log: str | None = None,
) -> list[dict[str, Any]]:
    """Part 3: GPQ-MFRL with sparse GPs until ``real_samples`` top-level (real) samples or
    ``cpu_budget`` CPU seconds, whichever comes first.

    Every ``chunk`` samples (all levels) it records the samples per level, CPU and wall seconds
    so far, CPU ms per sample over the chunk, inducing points and data per level, the peak
    resident memory, and the mean reward of the real samples taken in the chunk; every
    ``eval_every`` real samples also the greedy return at the top (`greedy_return`, not counted).
    Rows are printed and, with ``log``, appended to that file as JSON lines.
    """
    import json
    import resource

    from stable_baselines3.common.callbacks import BaseCallback

    from mf_agents.model_free import GPQMFRL

    model = GPQMFRL(
        gym.make("mf_gym/LaserNav180-v0"),
        inducing_fraction=fraction,
        max_inducing=max_inducing,
        retrain_every=retrain_every,
        factored=factored,
        seed=seed,
    )
    top = model.top
    rows: list[dict[str, Any]] = []
    cpu0, wall0 = time.process_time(), time.perf_counter()
    state: dict[str, Any] = {"cpu": 0.0, "n": 0, "top": 0, "next_eval": eval_every}

    def record(n: int, cpu: float, final: bool = False) -> None:
        per_level = model.samples_per_fidelity.tolist()
        top_q: Any = model.models[top]
        r_top = np.asarray(top_q._rewards[state["top"] :], dtype=np.float64)
        row: dict[str, Any] = {
            "samples": n,
            "per_level": per_level,
            "cpu_s": round(cpu, 2),
            "wall_s": round(time.perf_counter() - wall0, 2),
            "cpu_ms_per_sample": round(1000 * (cpu - state["cpu"]) / max(n - state["n"], 1), 2),
            "data": [q.n for q in model.models.values()],
            "inducing": [_inducing(q) for q in model.models.values()],
            "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
            "top_reward_per_sample": float(r_top.mean()) if len(r_top) else None,
            "switches": len(model.switch_history),
        }
        if per_level[top] >= state["next_eval"] or final:
            t = time.process_time()
            row["greedy_return"], row["greedy_steps"] = greedy_return(model, seed, eval_steps)
            row["eval_cpu_s"] = round(time.process_time() - t, 2)
            while state["next_eval"] <= per_level[top]:
                state["next_eval"] += eval_every
        state.update(cpu=cpu, n=n, top=top_q.n)
        rows.append(row)
        print(json.dumps(row), flush=True)
        if log is not None:
            with open(log, "a") as fh:
                fh.write(json.dumps(row) + "\n")

    class Clock(BaseCallback):
        def _on_step(self) -> bool:
            n = int(model.samples_per_fidelity.sum())
            cpu = time.process_time() - cpu0
            if n % chunk == 0:
                record(n, cpu)
            return cpu < cpu_budget and int(model.samples_per_fidelity[top]) < real_samples

    cap = "no cap" if max_inducing is None else f"at most {max_inducing}"
    print(
        f"Part 3: GPQ-MFRL, {fraction:.0%} sparse GPs ({cap} inducing points, retrain every "
        f"{retrain_every}, factored={factored}), until {real_samples} real samples or "
        f"{cpu_budget:.0f} CPU s",
        flush=True,
    )
    model.learn(total_timesteps=10**9, callback=Clock())
    record(int(model.samples_per_fidelity.sum()), time.process_time() - cpu0, final=True)
    print(
        f"  stopped at {int(model.samples_per_fidelity.sum())} samples "
        f"{model.samples_per_fidelity.tolist()} after {time.process_time() - cpu0:.1f} CPU s",
        flush=True,
    )
    return rows


def main(argv: list[str] | None = None) -> None:
    """Parse the command line and run the parts asked for."""
    parser = argparse.ArgumentParser(description="Sparse vs exact GPs on LaserNav180.")
    parser.add_argument("--samples", type=int, default=1000, help="training transitions")
    parser.add_argument("--test", type=int, default=300, help="held-out transitions")
    parser.add_argument("--steps", type=int, default=300, help="GPQ-MFRL samples in part 2")
    parser.add_argument(
        "--long", type=int, default=0, help="part 3: real (top-level) samples (0: skip)"
    )
    parser.add_argument("--fraction", type=float, default=0.05, help="part 3: inducing fraction")
    parser.add_argument(
        "--max-inducing", type=int, default=None, help="part 3: cap on inducing points"
    )
    parser.add_argument(
        "--retrain-every", type=int, default=1, help="part 3: samples between target sweeps"
    )
    parser.add_argument(
        "--query-set",
        action="store_true",
        help="part 3: the sparse GP's query set for next-state values (not factored)",
    )
    parser.add_argument("--eval-every", type=int, default=2000, help="part 3: real samples")
    parser.add_argument("--eval-steps", type=int, default=100, help="part 3: greedy steps")
    parser.add_argument("--log", default=None, help="part 3: append JSON rows to this file")
    parser.add_argument("--chunk", type=int, default=250, help="part 3: samples per report")
    parser.add_argument("--cpu-budget", type=float, default=600.0, help="part 3: CPU seconds")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--smoke", action="store_true", help="tiny sizes, seconds")
    args = parser.parse_args(argv)
    if args.smoke:
        args.samples, args.test, args.steps = 120, 40, 20
        args.long, args.chunk, args.eval_every, args.eval_steps = 5, 20, 5, 5
        args.cpu_budget = min(args.cpu_budget, 3.0)
    if args.samples:
        compare_regression(args.samples, args.test, seed=args.seed)
    if args.steps:
        compare_learners(args.steps, seed=args.seed)
    if args.long:
        long_run(
            args.long,
            args.chunk,
            args.cpu_budget,
            seed=args.seed,
            fraction=args.fraction,
            max_inducing=args.max_inducing,
            retrain_every=args.retrain_every,
            factored=not args.query_set,
            eval_every=args.eval_every,
            eval_steps=args.eval_steps,
            log=args.log,
        )


if __name__ == "__main__":
    main()
