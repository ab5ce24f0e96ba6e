"""Per-step GP cost and memory: mf_agents.gp (exact and sparse) against GPyTorch, in one process.

Two parts:

* ``scale`` (the default): per step (add one sample, then posterior mean and variance at the
  1764 registered query points of a 42 × 42 grid) and memory at n = 1k … 100k for the exact GP
  (up to ``--exact-max``), the sparse GP at 5 / 15 / 25 % and GPyTorch's SGPR
  (``InducingPointKernel``, ``set_train_data`` then predict) on the same inducing points. Each
  GP is built to ``n`` in one batch, then ``--steps`` single steps are timed (the mean, which
  includes any inducing point added on the way). The cost of one hyperparameter refit of the
  5 % GP (warm-started, on at most 500 samples) and of the rebuild a changed kernel costs are
  timed apart. Writes ``gp_engine_scale.csv`` and ``gp_engine_scale.png`` to ``--out``.
* ``exact``: the exact GP against GPyTorch's ``ExactGP`` (``set_train_data`` and fantasy
  updates), GPQ's growing query sets and the exact GP's memory.

Run: ``python benchmarks/gp_engine.py [--part scale|exact|all] [--quick]``.
"""

from __future__ import annotations

import argparse
import csv
import os
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

from mf_agents.gp import ExactGP, SEKernel, SparseGP

KERNEL = SEKernel(lengthscale=[0.3, 0.3, 0.5], outputscale=1.0, noise=1e-2)


def _data(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(n, 3))
    return X, np.sin(6 * X[:, 0]) * np.cos(3 * X[:, 1]) + X[:, 2] + 0.1 * rng.normal(size=n)


def _grid() -> np.ndarray:
    g = np.linspace(0, 1, 42)  # 42 × 42 states × 1 action column -> 1764 points
    xx, yy = np.meshgrid(g, g)
    return np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, 0.5)], axis=1)


def time_ours(n: int, repeats: int, Xq: np.ndarray) -> float:
    X, Y = _data(n + repeats)
    gp = ExactGP(3, 1, KERNEL, refresh_every=None)
    gp.add(X[:n], Y[:n])
    qid = gp.register_queries(Xq)
    gp.add(X[n], Y[n])
    gp.predict_registered(qid)  # warm-up
    t = time.perf_counter()
    for i in range(n + 1, n + repeats):
        gp.add(X[i], Y[i])
        gp.predict_registered(qid)
    return (time.perf_counter() - t) / max(repeats - 1, 1) * 1e3


def _gpytorch_model(X: np.ndarray, Y: np.ndarray):  # type: ignore[no-untyped-def]
    import gpytorch
    import torch

    class M(gpytorch.models.ExactGP):
        def __init__(self, x, y, lik):  # type: ignore[no-untyped-def]
            super().__init__(x, y, lik)
            self.mean_module = gpytorch.means.ZeroMean()
            self.covar_module = gpytorch.kernels.ScaleKernel(
                gpytorch.kernels.RBFKernel(ard_num_dims=3)
            )

        def forward(self, x):  # type: ignore[no-untyped-def]
            return gpytorch.distributions.MultivariateNormal(
                self.mean_module(x), self.covar_module(x)
            )

    lik = gpytorch.likelihoods.GaussianLikelihood().double()
    tx, ty = torch.as_tensor(X), torch.as_tensor(Y)
    m = M(tx, ty, lik).double()
    m.covar_module.base_kernel.lengthscale = torch.as_tensor(KERNEL.lengthscales(3))
    m.covar_module.outputscale = KERNEL.outputscale
    lik.noise = KERNEL.noise
    m.eval()
    lik.eval()
    return m


def time_gpytorch(n: int, repeats: int, Xq: np.ndarray) -> tuple[float, float]:
    import gpytorch
    import torch

    X, Y = _data(n + repeats)
    tq = torch.as_tensor(Xq)
    settings = (
        gpytorch.settings.fast_computations(False, False, False),
        gpytorch.settings.max_cholesky_size(10**7),
        gpytorch.settings.fast_pred_var(False),
    )
    for s in settings:
        s.__enter__()
    try:
        m = _gpytorch_model(X[:n], Y[:n])
        with torch.no_grad():
            m(tq).variance  # noqa: B018  (builds caches)
            t = time.perf_counter()
            for i in range(n, n + repeats):
                m.set_train_data(torch.as_tensor(X[: i + 1]), torch.as_tensor(Y[: i + 1]), False)
                post = m(tq)
                post.mean, post.variance  # noqa: B018
            t_set = (time.perf_counter() - t) / repeats * 1e3
        m = _gpytorch_model(X[:n], Y[:n])
        with torch.no_grad():
            m(tq).variance  # noqa: B018
        t = time.perf_counter()
        for i in range(n, n + repeats):
            with torch.no_grad():
                m = m.get_fantasy_model(
                    torch.as_tensor(X[i : i + 1]), torch.as_tensor(Y[i : i + 1])
                )
                post = m(tq)
                post.mean, post.variance  # noqa: B018
        t_fant = (time.perf_counter() - t) / repeats * 1e3
    finally:
        for s in reversed(settings):
            s.__exit__(None, None, None)
    return t_set, t_fant


def peak_memory(n: int, m: int) -> tuple[float, float]:
    X, Y = _data(n)
    rng = np.random.default_rng(1)
    tracemalloc.start()
    t = time.perf_counter()
    gp = ExactGP(3, 1, KERNEL, refresh_every=None)
    qid = gp.register_queries(rng.uniform(size=(m, 3)))
    gp.add(X[: n - 20], Y[: n - 20])
    for i in range(n - 20, n):
        gp.add(X[i], Y[i])
        gp.predict_registered(qid)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**30, time.perf_counter() - t


def gpq_targets(n: int, n_actions: int, repeats: int) -> tuple[float, float]:
    """GPQ: per step, add one sample, extend queries by |A| next-state points, reset targets."""
    X, Y = _data(n + repeats)
    rng = np.random.default_rng(2)
    gp = ExactGP(3, 1, KERNEL, refresh_every=None)
    gp.add(X[:n], Y[:n])
    qid = gp.register_queries(rng.uniform(size=(n_actions * n, 3)))
    t_ext = t_tgt = 0.0
    for i in range(n, n + repeats):
        t = time.perf_counter()
        gp.add(X[i], Y[i])
        gp.extend_queries(qid, rng.uniform(size=(n_actions, 3)))
        t_ext += time.perf_counter() - t
        t = time.perf_counter()
        gp.set_targets(Y[: i + 1] + rng.normal(size=i + 1) * 0.01)
        gp.predict_registered(qid)
        t_tgt += time.perf_counter() - t
    return t_ext / repeats * 1e3, t_tgt / repeats * 1e3


# ---------------------------------------------------------------------- scale
FRACTIONS = (0.05, 0.15, 0.25)


def _time_steps(
    gp: Any, qid: int, X: np.ndarray, Y: np.ndarray, n: int, steps: int
) -> tuple[float, float]:
    """Mean milliseconds (CPU, wall) of ``add`` + ``predict_registered`` for samples
    ``n … n+steps-1``."""
    c, t = time.process_time(), time.perf_counter()
    for i in range(n, n + steps):
        gp.add(X[i], Y[i])
        gp.predict_registered(qid)
    return (time.process_time() - c) / steps * 1e3, (time.perf_counter() - t) / steps * 1e3


def _built(
    make: Any, X: np.ndarray, Y: np.ndarray, n: int, Xq: np.ndarray
) -> tuple[Any, int, float, float]:
    """Build a GP on the first ``n`` samples in one batch, register ``Xq``, take one step;
    returns the GP, the query id, the build seconds and the peak traced memory (GiB)."""
    tracemalloc.start()
    t = time.perf_counter()
    gp = make()
    gp.add(X[:n], Y[:n])
    qid = gp.register_queries(Xq)
    gp.predict_registered(qid)
    secs = time.perf_counter() - t
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return gp, qid, secs, peak / 2**30


def _sgpr_step(
    X: np.ndarray, Y: np.ndarray, Z: np.ndarray, n: int, steps: int, Xq: np.ndarray
) -> tuple[float, float]:
    """GPyTorch's SGPR on inducing points ``Z``: mean ms of ``set_train_data`` with one more
    sample, then mean and variance at ``Xq`` (its caches are rebuilt from scratch each time)."""
    import gpytorch
    import torch

    class SGPR(gpytorch.models.ExactGP):
        def __init__(self, x, y, lik, z):  # type: ignore[no-untyped-def]
            super().__init__(x, y, lik)
            self.mean_module = gpytorch.means.ZeroMean()
            base = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=3))
            base.base_kernel.lengthscale = torch.as_tensor(KERNEL.lengthscales(3))
            base.outputscale = KERNEL.outputscale
            self.covar_module = gpytorch.kernels.InducingPointKernel(base, z, likelihood=lik)

        def forward(self, x):  # type: ignore[no-untyped-def]
            return gpytorch.distributions.MultivariateNormal(
                self.mean_module(x), self.covar_module(x)
            )

    lik = gpytorch.likelihoods.GaussianLikelihood().double()
    lik.noise = KERNEL.noise
    m = SGPR(torch.as_tensor(X[:n]), torch.as_tensor(Y[:n]), lik, torch.as_tensor(Z)).double()
    m.eval()
    lik.eval()
    tq = torch.as_tensor(Xq)
    tX, tY = torch.as_tensor(X), torch.as_tensor(Y)
    settings = gpytorch.settings
    with torch.no_grad(), settings.fast_pred_var(False), settings.sgpr_diagonal_correction(False):
        m(tq).variance  # noqa: B018
        c, t = time.process_time(), time.perf_counter()
        for i in range(n, n + steps):
            m.set_train_data(tX[: i + 1], tY[: i + 1], False)
            post = m(tq)
            post.mean, post.variance  # noqa: B018
    return (time.process_time() - c) / steps * 1e3, (time.perf_counter() - t) / steps * 1e3


def _refit_costs(gp: SparseGP) -> tuple[float, float]:
    """CPU milliseconds of one warm-started refit (as every 10 samples) and of the rebuild a
    changed kernel costs (``set_kernel`` with the same inducing points)."""
    t = time.process_time()
    gp._refit()  # warm-started on the current kernel, at most fit_max_points samples
    fit = (time.process_time() - t) * 1e3
    k = gp.kernel
    changed = SEKernel(k.lengthscales(3) * 1.1, k.outputscale, k.noise)
    t = time.process_time()
    gp.set_kernel(changed)
    return fit, (time.process_time() - t) * 1e3


def scale(
    sizes: list[int], steps: int, exact_max: int, sgpr_steps: int, out: Path | None
) -> list[dict[str, Any]]:
    """The scale table: one row per (n, GP)."""
    import torch

    torch.set_num_threads(1)  # one thread for every engine, as numpy's BLAS here

    Xq = _grid()
    rows: list[dict[str, Any]] = []

    def emit(row: dict[str, Any]) -> None:
        rows.append(row)
        print(
            f"{row['n']:>7} {row['gp']:>13} {row['inducing']:>6} {row['ms_per_step']:>10.2f} "
            f"{row['wall_ms']:>9.2f} "
            f"{row['memory_gib']:>8.3f} {row['build_s']:>8.1f} "
            + (f"{row['refit_ms']:>9.0f} {row['rebuild_ms']:>10.0f}" if "refit_ms" in row else ""),
            flush=True,
        )

    print(f"per step: add one sample + mean and variance at {len(Xq)} registered points, CPU ms")
    print("(process time, one thread) and wall ms; memory: peak traced while building to n and")
    print("taking a step (GiB); input dim 3; refit and rebuild (5 %) in CPU ms")
    print(
        f"{'n':>7} {'GP':>13} {'u':>6} {'CPU ms':>10} {'wall ms':>9} {'GiB':>8} {'build s':>8} "
        f"{'refit ms':>9} {'rebuild ms':>10}"
    )
    for n in sizes:
        X, Y = _data(n + steps)
        if n <= exact_max:
            gp, qid, secs, peak = _built(
                lambda: ExactGP(3, 1, KERNEL, refresh_every=None), X, Y, n, Xq
            )
            ms, wall = _time_steps(gp, qid, X, Y, n, steps)
            emit(
                {
                    "n": n,
                    "gp": "exact",
                    "inducing": n,
                    "ms_per_step": ms,
                    "wall_ms": wall,
                    "memory_gib": peak,
                    "build_s": secs,
                }
            )
            del gp
        for frac in FRACTIONS:
            gp, qid, secs, peak = _built(
                lambda f=frac: SparseGP(3, 1, KERNEL, inducing_fraction=f), X, Y, n, Xq
            )
            Z = gp.Z
            ms, wall = _time_steps(gp, qid, X, Y, n, steps)
            row = {
                "n": n,
                "gp": f"sparse {round(100 * frac)}%",
                "inducing": gp.num_inducing,
                "ms_per_step": ms,
                "wall_ms": wall,
                "memory_gib": peak,
                "build_s": secs,
            }
            if frac == FRACTIONS[0]:
                row["refit_ms"], row["rebuild_ms"] = _refit_costs(gp)
            emit(row)
            del gp
            ms, wall = _sgpr_step(X, Y, Z, n, sgpr_steps if n < 50_000 else 1, Xq)
            emit(
                {
                    "n": n,
                    "gp": f"SGPR {round(100 * frac)}%",
                    "inducing": len(Z),
                    "ms_per_step": ms,
                    "wall_ms": wall,
                    "memory_gib": float("nan"),
                    "build_s": float("nan"),
                }
            )
    _summary(rows)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        keys = [
            "n",
            "gp",
            "inducing",
            "ms_per_step",
            "wall_ms",
            "memory_gib",
            "build_s",
            "refit_ms",
            "rebuild_ms",
        ]
        with open(out / "gp_engine_scale.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, keys)
            w.writeheader()
            w.writerows(rows)
        _plot(rows, out / "gp_engine_scale.png")
        print(f"wrote {out / 'gp_engine_scale.csv'} and {out / 'gp_engine_scale.png'}")
    return rows


def _summary(rows: list[dict[str, Any]]) -> None:
    at = {(r["n"], r["gp"]): r for r in rows}
    ns = sorted({r["n"] for r in rows})
    print("exact / sparse 5 % per step:")
    crossover = None
    for n in ns:
        if (n, "exact") in at:
            ratio = at[n, "exact"]["ms_per_step"] / at[n, "sparse 5%"]["ms_per_step"]
            print(f"  n = {n}: {ratio:.1f}x")
            if ratio > 1 and crossover is None:
                crossover = n
            elif ratio <= 1:
                crossover = None
    print(f"crossover (sparse 5 % faster from this n on, among the sizes run): {crossover}")


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib.pyplot as plt

    colours = {"exact": "black", "5%": "tab:orange", "15%": "tab:green", "25%": "tab:red"}
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for label in dict.fromkeys(r["gp"] for r in rows):
        rs = [r for r in rows if r["gp"] == label]
        colour = colours.get(label.split()[-1], "grey")
        style = "--" if label.startswith("SGPR") else "-"
        x = [r["n"] for r in rs]
        axes[0].plot(x, [r["ms_per_step"] for r in rs], style, color=colour, marker="o", ms=3,
                     label=label)  # fmt: skip
        if not label.startswith("SGPR"):
            axes[1].plot(x, [r["memory_gib"] for r in rs], color=colour, marker="o", ms=3,
                         label=label)  # fmt: skip
    ylabels = ["CPU ms per step (add + predict at 1764 points)", "peak GiB"]
    for ax, ylabel in zip(axes, ylabels, strict=True):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("n (samples)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=6, ncol=2)
    axes[0].axhline(5.0, color="grey", lw=0.5)
    axes[1].axhline(2.0, color="grey", lw=0.5)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------- exact
def exact_part(args: argparse.Namespace) -> None:
    """The exact GP against GPyTorch's ExactGP, GPQ's growing query sets, exact memory."""
    Xq = _grid()
    print(f"per-step add + predict at {len(Xq)} fixed query points (ms), input dim 3, float64")
    print(f"{'n':>6} {'ours':>8} {'set_train_data':>15} {'fantasy':>10} {'x set':>8} {'x fant':>8}")
    for n in args.exact_sizes:
        ours = time_ours(n, args.ours_repeats, Xq)
        reps = args.repeats if n < 5000 else max(1, args.repeats // 2)
        t_set, t_fant = time_gpytorch(n, reps, Xq)
        print(
            f"{n:>6} {ours:>8.2f} {t_set:>15.1f} {t_fant:>10.1f} "
            f"{t_set / ours:>8.0f} {t_fant / ours:>8.0f}"
        )
    if not args.quick:
        t_ext, t_tgt = gpq_targets(2000, 19, 3)
        print(
            f"GPQ n=2000, 19·n growing queries: add+extend {t_ext:.1f} ms, "
            f"set_targets+predict_registered {t_tgt:.1f} ms"
        )
        peak, secs = peak_memory(args.memory_n, len(Xq))
        print(
            f"peak traced memory at n={args.memory_n}, {len(Xq)} queries: {peak:.2f} GiB "
            f"(build {secs:.0f} s)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--part", choices=["scale", "exact", "all"], default="scale")
    parser.add_argument(
        "--sizes", type=int, nargs="+", default=[1000, 2000, 5000, 10_000, 20_000, 50_000, 100_000]
    )
    parser.add_argument("--steps", type=int, default=200, help="steps timed per GP (scale)")
    parser.add_argument("--sgpr-steps", type=int, default=3, help="steps timed for GPyTorch SGPR")
    parser.add_argument("--exact-max", type=int, default=10_000, help="largest n for exact")
    parser.add_argument("--out", type=Path, default=Path("results/gp_engine"))
    parser.add_argument("--exact-sizes", type=int, nargs="+", default=[500, 1000, 2000, 5000])
    parser.add_argument("--repeats", type=int, default=5, help="steps timed for GPyTorch (exact)")
    parser.add_argument("--ours-repeats", type=int, default=50, help="steps timed for ours (exact)")
    parser.add_argument("--quick", action="store_true", help="small sizes, no memory test")
    parser.add_argument("--memory-n", type=int, default=10_000)
    args = parser.parse_args()
    if args.quick:
        args.sizes, args.steps, args.sgpr_steps, args.exact_max = [1000, 2000], 20, 1, 2000
        args.exact_sizes, args.repeats, args.ours_repeats = [500, 1000], 2, 10
    if args.part in ("scale", "all"):
        scale(args.sizes, args.steps, args.exact_max, args.sgpr_steps, args.out)
    if args.part in ("exact", "all"):
        exact_part(args)


if __name__ == "__main__":
    main()
