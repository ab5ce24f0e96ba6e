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

Part 3 (``--long N``) is one long GPQ-MFRL run with 5 % sparse GPs: it prints the CPU time of
every ``--chunk`` samples and stops at ``N`` samples or after ``--cpu-budget`` CPU seconds,
whichever comes first.

Run::

    python examples/sparse_lasernav180.py --samples 1000 --steps 300
    python examples/sparse_lasernav180.py --samples 0 --steps 0 --long 20000 --cpu-budget 600
    python examples/sparse_lasernav180.py --smoke     # seconds
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import mf_gym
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


def long_run(samples: int, chunk: int, cpu_budget: float, seed: int = 0) -> list[dict[str, float]]:
    """Part 3: GPQ-MFRL with 5 % sparse GPs for up to ``samples`` samples or ``cpu_budget``
    CPU seconds; returns one row per ``chunk`` samples (samples so far, per level, CPU and wall
    seconds so far, inducing points per level)."""
    from stable_baselines3.common.callbacks import BaseCallback

    from mf_agents.model_free import GPQMFRL

    model = GPQMFRL(gym.make("mf_gym/LaserNav180-v0"), inducing_fraction=0.05, seed=seed)
    rows: list[dict[str, float]] = []
    cpu0, wall0 = time.process_time(), time.perf_counter()

    class Clock(BaseCallback):
        def _on_step(self) -> bool:
            n = int(model.samples_per_fidelity.sum())
            cpu = time.process_time() - cpu0
            if n % chunk == 0:
                per_level = model.samples_per_fidelity.tolist()
                gps = [getattr(q, "gp", None) for q in model.models.values()]
                inducing = [getattr(gp, "num_inducing", 0) for gp in gps]
                rows.append({"samples": n, "cpu_s": cpu, "wall_s": time.perf_counter() - wall0})
                print(
                    f"  {n:>6} samples {per_level}: CPU {cpu:8.1f} s, "
                    f"inducing points per level {inducing}",
                    flush=True,
                )
            return cpu < cpu_budget

    print(f"Part 3: GPQ-MFRL, 5 % sparse GPs, up to {samples} samples or {cpu_budget:.0f} CPU s")
    model.learn(total_timesteps=samples, callback=Clock())
    print(
        f"  stopped at {int(model.samples_per_fidelity.sum())} samples "
        f"{model.samples_per_fidelity.tolist()} after {time.process_time() - cpu0:.1f} CPU s"
    )
    return rows


def main(argv: list[str] | None = None) -> None:
    """Parse the command line and run the parts asked for."""
    parser = argparse.ArgumentParser(description="Sparse vs exact GPs on LaserNav180.")
    parser.add_argument("--samples", type=int, default=1000, help="training transitions")
    parser.add_argument("--test", type=int, default=300, help="held-out transitions")
    parser.add_argument("--steps", type=int, default=300, help="GPQ-MFRL samples in part 2")
    parser.add_argument("--long", type=int, default=0, help="samples of part 3 (0: skip)")
    parser.add_argument("--chunk", type=int, default=250, help="part 3: samples per report")
    parser.add_argument("--cpu-budget", type=float, default=600.0, help="part 3: CPU seconds")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--smoke", action="store_true", help="tiny sizes, seconds")
    args = parser.parse_args(argv)
    if args.smoke:
        args.samples, args.test, args.steps = 120, 40, 20
        args.long, args.chunk = 40, 20
    if args.samples:
        compare_regression(args.samples, args.test, seed=args.seed)
    if args.steps:
        compare_learners(args.steps, seed=args.seed)
    if args.long:
        long_run(args.long, args.chunk, args.cpu_budget, seed=args.seed)


if __name__ == "__main__":
    main()
