"""How the GP classes save themselves: one ``state_dict`` of plain values, used by pickle too.

Every GP (`ExactGP`, `AR1GP`, `SparseGP`) writes its data, options and query sets with
``state_dict()`` and rebuilds from it with ``from_state_dict`` (factors and caches recomputed),
so a pickle or a saved learner holds arrays and numbers, never a Cholesky factor. The exact
GPs share the part held by their incremental posterior.
"""

from __future__ import annotations

from typing import Any

from mf_agents.gp.posterior import IncrementalPosterior

__all__ = ["PicklesByStateDict", "posterior_options", "posterior_state", "restore_posterior"]


class PicklesByStateDict:
    """Pickling (and ``copy.deepcopy``) through the subclass's ``state_dict`` and
    ``from_state_dict``."""

    def __getstate__(self) -> dict[str, Any]:
        gp: Any = self
        return dict(gp.state_dict())

    def __setstate__(self, state: dict[str, Any]) -> None:
        cls: Any = type(self)
        self.__dict__.update(cls.from_state_dict(state).__dict__)


def posterior_state(post: IncrementalPosterior) -> dict[str, Any]:
    """The options, data and query sets an exact GP's posterior holds, as plain values."""
    return {
        "mean": post.mean,
        "jitter": post.jitter,
        "max_jitter": post.max_jitter,
        "refresh_every": post.refresh_every,
        "X": post.X,
        "Y": post.Y,
        "sample_jitter": post.jitters,
        "queries": [(qid, post.query_points(qid)) for qid in post.query_ids()],
        "next_qid": post._next_qid,
    }


def posterior_options(d: dict[str, Any]) -> dict[str, Any]:
    """The constructor options `posterior_state` saved (``mean``, ``jitter``, ...)."""
    return {k: d[k] for k in ("mean", "jitter", "max_jitter", "refresh_every")}


def restore_posterior(post: IncrementalPosterior, d: dict[str, Any]) -> None:
    """Put back the data and query sets `posterior_state` saved (refactorises once)."""
    post.restore(d["X"], d["Y"], d["sample_jitter"], d["queries"], d["next_qid"])
