"""QFunctionGP's memory along a run: what it holds stays within a bounded factor of what it uses
(issue 30, item 4; the long run is ``benchmarks/long_run.py``)."""

from __future__ import annotations

import tracemalloc
from typing import Any

import numpy as np

from mf_agents.gp import SEKernel
from mf_agents.gp.posterior import RowBuffer
from mf_agents.model_free.qmodel import LowerLevelPrior, QFunctionGP

D, A, GAMMA = 6, 4, 0.9


def _levels(n: int, **kw: Any) -> tuple[QFunctionGP, QFunctionGP]:
    """Two factored sparse levels (the second's prior the first's mean) fed ``n`` samples in
    turns of 25, as GPQ-MFRL's levels are."""
    kernel = SEKernel(np.r_[np.full(D, 1.5), 0.8], 100.0, 1.0)
    options: dict[str, Any] = {"inducing_fraction": 0.2, "local_std": 20, "factored": True}
    options.update(kw)
    q0 = QFunctionGP(D, A, kernel, q_init=30.0, gamma=GAMMA, **options)
    q1 = QFunctionGP(
        D, A, kernel, q_init=30.0, gamma=GAMMA, prior=LowerLevelPrior(q0, 2.0), **options
    )
    rng = np.random.default_rng(0)
    for t in range(n):
        s = rng.normal(size=D)
        q = (q0, q1)[(t // 25) % 2]
        q.add(s, int(rng.integers(A)), float(rng.normal()), s + 0.2 * rng.normal(size=D), False)
        q.predict_all(s)  # as chooseAction does: the prior resynchronises, blocks fill
    return q0, q1


def test_kernel_blocks_grow_each_side_only_when_it_is_short() -> None:
    # Growing both sides whenever either was short compounded the spare capacity: on
    # LaserNav180 the blocks had columns for many times the inducing points
    for q in _levels(900, inducing_fraction=0.05, local_std=None, retrain_every=3):
        for rows in (q._rows, q._next_rows):
            for entry in rows._blocks.values():
                block, u, k = entry[4], len(entry[2]), entry[3]
                assert block.shape[0] <= max(1.25 * k + 64, k), (block.shape, k)
                assert block.shape[1] <= max(1.25 * u + 16, u), (block.shape, u)


def test_memory_report_covers_what_tracemalloc_sees() -> None:
    # the arrays a level reports are the memory its samples cost, within a bounded factor
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        levels = _levels(150)
        held = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    reported = sum(sum(q.memory_report().values()) for q in levels)
    assert 0.5 * held <= reported <= 1.5 * held, (reported, held)


def test_a_levels_transitions_are_not_one_object_per_sample() -> None:
    q0, _ = _levels(60)
    for buf in (q0._rewards, q0._terminal, q0._next_obs, q0._px, q0._pn):
        assert isinstance(buf, RowBuffer)
    assert len(q0._next_obs) == q0.n and q0._prior_next.shape == (0, A)  # no prior at level 0


def test_row_buffer_grows_geometrically_and_reads_like_a_list() -> None:
    buf = RowBuffer((3,))
    allocations = 0
    for i in range(1000):
        before = buf._data
        buf.append(np.full(3, float(i)))
        allocations += buf._data is not before
    assert allocations < 20
    assert len(buf) == 1000 and buf[999].tolist() == [999.0] * 3
    assert np.asarray(buf).shape == (1000, 3) and [r[0] for r in buf][:3] == [0.0, 1.0, 2.0]
    copy = np.asarray(buf)
    buf.replace(np.zeros((2, 3)))
    assert len(buf) == 2 and copy[5, 0] == 5.0  # asarray copied
