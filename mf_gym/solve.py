"""The solve-budget chains: standard Gymnasium tasks under the cheap levels' physics shifts.

``mf_gym/Solve-v0`` is one registered chain per ``(task, chain)``:
``gym.make("mf_gym/Solve-v0", task="CartPole", chain="mild")``. The top level is always the
unchanged Gymnasium task (its ``reward_threshold`` is the target of the ``solve`` experiment);
below it, the same task with one physics parameter scaled by the factors the off-dynamics
benchmarks use (ODRL, Lyu et al. 2024, scales gravity, friction and masses by 0.1, 0.5, 2 and
5): **mild** 0.5, **strong** 0.1. ``chain="three"`` stacks both: strong, mild, the task.
Costs are ``(1, 100)`` for two levels and ``(1, 10, 100)`` for three, as the suite's.

Example:
    >>> chain = make_solve_chain("Pendulum", "three")
    >>> [round(float(e.env.unwrapped.g), 2) for e in chain.envs], chain.costs.tolist()
    ([1.0, 5.0, 10.0], [1.0, 10.0, 100.0])
"""

from __future__ import annotations

from typing import Any, NamedTuple

from mf_gym.core import ChainError, MultiFidelityEnv
from mf_gym.shift import shifted_chain

__all__ = ["SHIFT_FACTORS", "SOLVE_CHAINS", "SOLVE_TASKS", "SolveTask", "make_solve_chain"]


class SolveTask(NamedTuple):
    """One task of the solve-budget benchmark.

    Attributes:
        env_id: The Gymnasium id of every level (the top unchanged).
        params: The physics parameters a cheap level scales, and their value at the top
            (``make_kwargs`` for LunarLander, whose gravity is a constructor argument).
        make_kwargs: Whether ``params`` are ``gym.make`` arguments rather than attributes.
    """

    env_id: str
    params: dict[str, float]
    make_kwargs: bool = False


#: The scale of the shifted parameters at each cheap level, by chain.
SHIFT_FACTORS: dict[str, tuple[float, ...]] = {
    "mild": (0.5,),
    "strong": (0.1,),
    "three": (0.1, 0.5),
}
SOLVE_CHAINS: tuple[str, ...] = tuple(SHIFT_FACTORS)

#: The tasks and what their cheap levels change: gravity where the task has it, both link
#: masses on Acrobot (its gravity is a constant inside the dynamics), the gravity vector's z
#: component on MuJoCo's InvertedPendulum (the shift's ``gravity`` parameter: a factor would
#: need the top's value, -9.81).
SOLVE_TASKS: dict[str, SolveTask] = {
    "CartPole": SolveTask("CartPole-v1", {"gravity": 9.8}),
    "Acrobot": SolveTask("Acrobot-v1", {"LINK_MASS_1": 1.0, "LINK_MASS_2": 1.0}),
    "MountainCar": SolveTask("MountainCar-v0", {"gravity": 0.0025}),
    "LunarLander": SolveTask("LunarLander-v3", {"gravity": -10.0}, make_kwargs=True),
    "Pendulum": SolveTask("Pendulum-v1", {"g": 10.0}),
    "InvertedPendulum": SolveTask("InvertedPendulum-v5", {"gravity": -9.81}),
}


def _level(task: SolveTask, factor: float) -> dict[str, Any]:
    scaled = {k: v * factor for k, v in task.params.items()}
    return {"make_kwargs": scaled} if task.make_kwargs else scaled


def make_solve_chain(
    task: str = "CartPole", chain: str = "mild", **chain_kwargs: Any
) -> MultiFidelityEnv:
    """The chain ``chain`` (``"mild"``, ``"strong"``, ``"three"``) of ``task`` (a key of
    `SOLVE_TASKS`).

    Args:
        task: E.g. ``"CartPole"``.
        chain: ``"mild"``: one cheap level with the shifted parameters at 0.5 of the top's;
            ``"strong"``: at 0.1; ``"three"``: both, strong lowest.
        **chain_kwargs: Passed to [`shifted_chain`][mf_gym.shift.shifted_chain].

    Raises:
        ChainError: For an unknown task or chain (the message names the keyword and lists them).
    """
    if not isinstance(task, str) or task not in SOLVE_TASKS:
        raise ChainError(f"unknown task {task!r}; choose from: {', '.join(SOLVE_TASKS)}")
    if not isinstance(chain, str) or chain not in SHIFT_FACTORS:
        raise ChainError(f"unknown chain {chain!r}; choose from: {', '.join(SOLVE_CHAINS)}")
    entry = SOLVE_TASKS[task]
    levels = [_level(entry, f) for f in SHIFT_FACTORS[chain]] + [{}]
    chain_kwargs.setdefault("costs", (1.0, 100.0) if len(levels) == 2 else (1.0, 10.0, 100.0))
    return shifted_chain(entry.env_id, levels, **chain_kwargs)
