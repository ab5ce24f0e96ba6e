"""Per-step GP cost: mf_agents.gp against GPyTorch / BoTorch, in one process.

Run: ``python benchmarks/gp_engine.py [--sizes 500 1000 2000 5000] [--repeats 5] [--quick]``.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np

from mf_agents.gp import ExactGP, SEKernel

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


def time_sparse(n: int, fraction: float, repeats: int, Xq: np.ndarray) -> tuple[float, float]:
    """Per step at ``n`` samples: ours (SparseGP, inducing points refreshed every 10 samples)
    against GPyTorch's SGPR (``InducingPointKernel``) rebuilt with ``set_train_data``; both
    predict mean and variance at ``Xq``. Returns milliseconds (ours, GPyTorch)."""
    import gpytorch
    import torch

    from mf_agents.gp import SparseGP

    X, Y = _data(n + repeats)
    gp = SparseGP(3, 1, KERNEL, inducing_fraction=fraction, refresh_every=10)
    gp.add(X[:n], Y[:n])
    qid = gp.register_queries(Xq)
    gp.predict_registered(qid)
    t = time.perf_counter()
    for i in range(n, n + repeats):
        gp.add(X[i], Y[i])
        gp.predict_registered(qid)
    ours = (time.perf_counter() - t) / repeats * 1e3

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
    z = torch.as_tensor(gp.Z).clone()
    m = SGPR(torch.as_tensor(X[:n]), torch.as_tensor(Y[:n]), lik, z).double().eval()
    lik.eval()
    tq = torch.as_tensor(Xq)
    with torch.no_grad(), gpytorch.settings.fast_pred_var(False):
        m(tq).variance  # noqa: B018
        t = time.perf_counter()
        for i in range(n, n + repeats):
            m.set_train_data(torch.as_tensor(X[: i + 1]), torch.as_tensor(Y[: i + 1]), False)
            post = m(tq)
            post.mean, post.variance  # noqa: B018
    theirs = (time.perf_counter() - t) / repeats * 1e3
    return ours, theirs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000, 5000])
    parser.add_argument("--repeats", type=int, default=5, help="steps timed for GPyTorch")
    parser.add_argument("--ours-repeats", type=int, default=50, help="steps timed for ours")
    parser.add_argument("--quick", action="store_true", help="small sizes, no memory test")
    parser.add_argument("--memory-n", type=int, default=10_000)
    args = parser.parse_args()
    if args.quick:
        args.sizes, args.repeats, args.ours_repeats = [500, 1000], 2, 10
    Xq = _grid()
    print(f"per-step add + predict at {len(Xq)} fixed query points (ms), input dim 3, float64")
    print(f"{'n':>6} {'ours':>8} {'set_train_data':>15} {'fantasy':>10} {'x set':>8} {'x fant':>8}")
    for n in args.sizes:
        ours = time_ours(n, args.ours_repeats, Xq)
        reps = args.repeats if n < 5000 else max(1, args.repeats // 2)
        t_set, t_fant = time_gpytorch(n, reps, Xq)
        print(
            f"{n:>6} {ours:>8.2f} {t_set:>15.1f} {t_fant:>10.1f} "
            f"{t_set / ours:>8.0f} {t_fant / ours:>8.0f}"
        )
    print("sparse, per-step add + predict at the same queries (ms)")
    print(f"{'n':>6} {'inducing':>9} {'ours':>8} {'GPyTorch SGPR':>14} {'ratio':>7}")
    for n in [500, 1000] if args.quick else [1000, 2000]:
        for frac in (0.05, 0.15, 0.25):
            ours_s, theirs_s = time_sparse(n, frac, max(args.repeats, 10), Xq)
            print(f"{n:>6} {frac:>9.0%} {ours_s:>8.2f} {theirs_s:>14.1f} {theirs_s / ours_s:>7.0f}")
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


if __name__ == "__main__":
    main()
