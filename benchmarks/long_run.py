"""The long GPQ-MFRL run on LaserNav180 with sparse GPs: memory and CPU per sample along it.

The run of ``docs/results.md`` ("A long GPQ-MFRL run on LaserNav180 with sparse GPs"): GPQ-MFRL
with 5 % sparse GPs, ``factored=True``, ``max_inducing=1000`` and ``retrain_every=10``, seed 0,
until ``--real`` real (top-level) samples. Every ``--every`` samples (all levels) it logs

* ``rss_mib`` / ``hwm_mib``: the resident set and its peak so far (``VmRSS`` / ``VmHWM`` of
  ``/proc/self/status``);
* ``traced_mib`` / ``traced_peak_mib``: tracemalloc's current and peak traced memory since the
  last row (``--tracemalloc``; numpy registers its array buffers with tracemalloc, so these
  count every array the run allocates, temporaries included); torch tensors are not traced,
  so ``torch_mib`` sums the storage of the live tensors the garbage collector sees (0 when
  torch is not imported);
* ``accounted_mib``: the arrays the learner holds, by
  [`QFunctionGP.memory_report`][mf_agents.model_free.qmodel.QFunctionGP.memory_report]
  summed over the levels (allocated capacity, not only the rows in use): the sparse GPs' data,
  ``A``, factors and caches, the kernel blocks of the factored means, the scaled inputs of the
  local std, the prior values and the transitions;
* ``cpu_ms_per_sample`` over the last window, samples per level, inducing points.

Writes ``long_run.csv`` and ``long_run.png`` (matplotlib) to ``--out``; with ``--snapshot N``
also tracemalloc's top allocation sites (by traceback) at ``N`` samples, to
``snapshot_N.txt``.

Example:
    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/long_run.py --real 20000 --every 1000 \
        --out /tmp/longrun --tracemalloc
    python benchmarks/long_run.py --samples 3000 --every 500 --tracemalloc --snapshot 3000
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse
import csv
import gc
import json
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback

import mf_gym  # noqa: F401  (registers the chains)
from mf_agents.model_free import GPQMFRL

LASERNAV180 = "mf_gym/LaserNav180-v0"
MIB = 2**20
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "sparse_lasernav180.py"


def greedy_return(model: GPQMFRL, seed: int, steps: int) -> tuple[float, int]:
    """The example's greedy evaluation (a separate copy of the chain pinned at the top)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("sparse_lasernav180", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result: tuple[float, int] = module.greedy_return(model, seed, steps)
    return result


def proc_status() -> dict[str, float]:
    """``VmRSS`` and ``VmHWM`` of this process in MiB (Linux)."""
    out = {"rss_mib": float("nan"), "hwm_mib": float("nan")}
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(("VmRSS:", "VmHWM:")):
                    key = "rss_mib" if line.startswith("VmRSS") else "hwm_mib"
                    out[key] = int(line.split()[1]) / 1024
    except OSError:
        pass
    return out


def malloc_info() -> dict[str, float]:
    """glibc's ``mallinfo2``: ``heap_mib`` (the arenas' size: freed memory the allocator
    keeps counts here, fragmentation included), ``heap_used_mib`` (in use in the arenas) and
    ``mmap_mib`` (blocks mapped on their own, returned to the system when freed); empty off
    glibc."""
    import ctypes

    class MallInfo2(ctypes.Structure):
        _fields_ = [
            (name, ctypes.c_size_t)
            for name in (
                "arena",
                "ordblks",
                "smblks",
                "hblks",
                "hblkhd",
                "usmblks",
                "fsmblks",
                "uordblks",
                "fordblks",
                "keepcost",
            )
        ]

    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallinfo2.restype = MallInfo2
        info = libc.mallinfo2()
    except (OSError, AttributeError):
        return {}
    return {
        "heap_mib": round(info.arena / MIB, 1),
        "heap_used_mib": round(info.uordblks / MIB, 1),
        "mmap_mib": round(info.hblkhd / MIB, 1),
    }


def torch_bytes() -> int:
    """Bytes of the storage of every live torch tensor (0 without torch imported)."""
    torch = sys.modules.get("torch")
    if torch is None:
        return 0
    seen: set[int] = set()
    total = 0
    for obj in gc.get_objects():
        try:
            if isinstance(obj, torch.Tensor):
                storage = obj.untyped_storage()
                ptr = storage.data_ptr()
                if ptr not in seen:
                    seen.add(ptr)
                    total += storage.nbytes()
        except Exception:  # a tensor without storage (meta, sparse)
            continue
    return total


def accounted(model: GPQMFRL) -> dict[str, int]:
    """The learner's arrays summed over its levels, by part (bytes)."""
    total: dict[str, int] = {}
    for q in model.models.values():
        for key, value in q.memory_report().items():  # type: ignore[union-attr]
            total[key] = total.get(key, 0) + value
    return total


def make_model(args: argparse.Namespace) -> GPQMFRL:
    return GPQMFRL(
        gym.make(LASERNAV180),
        inducing_fraction=args.fraction,
        max_inducing=args.max_inducing,
        retrain_every=args.retrain_every,
        factored=True,
        seed=args.seed,
    )


def run(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Run the learner and return the logged rows (also written as CSV and JSON lines)."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.tracemalloc:
        tracemalloc.start(args.frames)
    model = make_model(args)
    top = model.top
    rows: list[dict[str, Any]] = []
    cpu0, wall0 = time.process_time(), time.perf_counter()
    last = {"cpu": 0.0, "n": 0, "next_eval": args.eval_every}
    snapshots = set(args.snapshot)
    log = open(out / "long_run.jsonl", "w")  # closed below

    def record(n: int) -> None:
        cpu = time.process_time() - cpu0
        row: dict[str, Any] = {
            "samples": n,
            "per_level": model.samples_per_fidelity.tolist(),
            "cpu_s": round(cpu, 2),
            "wall_s": round(time.perf_counter() - wall0, 1),
            "cpu_ms_per_sample": round(1000 * (cpu - last["cpu"]) / max(n - last["n"], 1), 2),
            "inducing": [int(q.gp.num_inducing) for q in model.models.values()],  # type: ignore[union-attr]
        }
        if args.eval_every and row["per_level"][top] >= last["next_eval"]:
            t = time.process_time()
            ret, steps = greedy_return(model, args.seed, args.eval_steps)
            row["greedy_return"], row["greedy_steps"] = ret, steps
            row["eval_cpu_s"] = round(time.process_time() - t, 2)
            while last["next_eval"] <= row["per_level"][top]:
                last["next_eval"] += args.eval_every
        parts = accounted(model)
        row["accounted_mib"] = round(sum(parts.values()) / MIB, 1)
        row.update(proc_status())
        if args.tracemalloc:
            current, peak = tracemalloc.get_traced_memory()
            row["traced_mib"] = round(current / MIB, 1)
            row["traced_peak_mib"] = round(peak / MIB, 1)
            tracemalloc.reset_peak()
        row.update(malloc_info())
        row["torch_mib"] = round(torch_bytes() / MIB, 1)
        row["parts_mib"] = {k: round(v / MIB, 1) for k, v in parts.items()}
        row["rss_mib"], row["hwm_mib"] = round(row["rss_mib"], 1), round(row["hwm_mib"], 1)
        last.update(cpu=time.process_time() - cpu0, n=n)
        rows.append(row)
        print(json.dumps(row), flush=True)
        log.write(json.dumps(row) + "\n")
        log.flush()
        if args.tracemalloc and n in snapshots:
            snap = tracemalloc.take_snapshot()
            with open(out / f"snapshot_{n}.txt", "w") as fh:
                for stat in snap.statistics("traceback")[:25]:
                    fh.write(f"{stat.size / MIB:.1f} MiB in {stat.count} blocks\n")
                    fh.write("\n".join("    " + line for line in stat.traceback.format()) + "\n")

    decisions: list[str] = []

    class Clock(BaseCallback):
        def _on_step(self) -> bool:
            n = int(model.samples_per_fidelity.sum())
            if args.decisions:
                decisions.append(f"{self.locals['level']} {self.locals['action']}")
            if n % args.every == 0:
                record(n)
            if args.samples and n >= args.samples:
                return False
            return int(model.samples_per_fidelity[top]) < args.real

    model.learn(total_timesteps=10**9, callback=Clock())
    n = int(model.samples_per_fidelity.sum())
    if not rows or rows[-1]["samples"] != n:
        record(n)
    log.close()
    if args.decisions:
        (out / "decisions.txt").write_text("\n".join(decisions) + "\n")
    write_csv(rows, out / "long_run.csv")
    plot(rows, out / "long_run.png")
    return rows


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    keys = list(dict.fromkeys(k for row in rows for k in row if k != "parts_mib"))
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(keys)
        for row in rows:
            values = [row.get(k, "") for k in keys]
            writer.writerow([json.dumps(v) if isinstance(v, list) else v for v in values])


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib.pyplot as plt

    x = [r["samples"] for r in rows]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    ax1.plot(x, [r["hwm_mib"] for r in rows], label="peak RSS (VmHWM)")
    ax1.plot(x, [r["rss_mib"] for r in rows], label="RSS")
    if "traced_peak_mib" in rows[0]:
        ax1.plot(x, [r["traced_peak_mib"] for r in rows], label="tracemalloc peak (window)")
    ax1.plot(x, [r["accounted_mib"] for r in rows], label="accounted arrays")
    ax1.plot(x, [1.5 * r["accounted_mib"] for r in rows], "k:", label="1.5 × accounted")
    ax1.set_xlabel("samples (all levels)")
    ax1.set_ylabel("MiB")
    ax1.legend()
    ax2.plot(x, [r["cpu_ms_per_sample"] for r in rows])
    ax2.set_xlabel("samples (all levels)")
    ax2.set_ylabel("CPU ms per sample (window)")
    fig.suptitle("GPQ-MFRL on LaserNav180, 5 % sparse GPs: memory and CPU along the run")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--real", type=int, default=20000, help="stop at this many real samples")
    parser.add_argument("--samples", type=int, default=0, help="or at this many samples (0: off)")
    parser.add_argument("--every", type=int, default=1000, help="samples between rows")
    parser.add_argument("--fraction", type=float, default=0.05)
    parser.add_argument("--max-inducing", type=int, default=1000)
    parser.add_argument("--retrain-every", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-every", type=int, default=2000, help="real samples (0: off)")
    parser.add_argument("--eval-steps", type=int, default=100, help="greedy steps")
    parser.add_argument("--tracemalloc", action="store_true", help="trace allocations")
    parser.add_argument("--frames", type=int, default=1, help="tracemalloc traceback depth")
    parser.add_argument("--snapshot", type=int, nargs="*", default=[], help="samples to snapshot")
    parser.add_argument(
        "--decisions", action="store_true", help="write decisions.txt (level, action per sample)"
    )
    parser.add_argument("--out", default="results/long_run")
    run(parser.parse_args(argv))


if __name__ == "__main__":
    main()
