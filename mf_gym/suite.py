"""A benchmark suite of chains built from Gymnasium environments with `mf_gym.shift`.

Each entry of `SUITE` is a chain of shifted versions of one Gymnasium environment, lowest
fidelity first, registered as ``mf_gym/<Name>-v0``: the physics shifts are of the size the
off-dynamics literature uses (gravity, friction, mass or length changed by 20–100 %), and the
three-level versions add a coarser control step or sensor noise at the cheap end. Costs are
``(1, 100)`` for two levels and ``(1, 10, 100)`` for three.

Example:
    >>> import gymnasium as gym
    >>> import mf_gym
    >>> env = gym.make("mf_gym/CartPoleMF-v0")
    >>> env.unwrapped.n_fidelities, env.unwrapped.costs.tolist()
    (2, [1.0, 100.0])
"""

from __future__ import annotations

from typing import Any, NamedTuple

from mf_gym.core import MultiFidelityEnv
from mf_gym.shift import shifted_chain

__all__ = ["SUITE", "SuiteChain", "make_suite_chain"]


class SuiteChain(NamedTuple):
    """One chain of the suite.

    Attributes:
        env_id: The Gymnasium environment every level is made from (the top level unchanged).
        levels: One shift per level (see `mf_gym.shift.Shift.of`), lowest fidelity first.
        description: What the lower levels change.
    """

    env_id: str
    levels: tuple[dict[str, Any], ...]
    description: str


#: The suite, by registered name (``mf_gym/<name>-v0``).
SUITE: dict[str, SuiteChain] = {
    "CartPoleMF": SuiteChain(
        "CartPole-v1",
        ({"length": 0.8, "force_mag": 12.0}, {}),
        "pole 1.6x longer, push 1.2x stronger",
    ),
    "CartPoleMF3": SuiteChain(
        "CartPole-v1",
        ({"length": 0.8, "force_mag": 12.0, "frame_skip": 2}, {"length": 0.65}, {}),
        "pole 1.6x longer, push 1.2x stronger, each action held twice; then pole 1.3x longer",
    ),
    "MountainCarMF": SuiteChain(
        "MountainCar-v0",
        ({"force": 0.0015}, {}),
        "engine 1.5x stronger",
    ),
    "MountainCarMF3": SuiteChain(
        "MountainCar-v0",
        ({"force": 0.0015}, {"force": 0.0012, "gravity": 0.0027}, {}),
        "engine 1.5x stronger; then 1.2x stronger with 8 % more gravity",
    ),
    "AcrobotMF": SuiteChain(
        "Acrobot-v1",
        ({"LINK_MASS_2": 0.7, "LINK_LENGTH_1": 0.8}, {}),
        "second link 30 % lighter, first 20 % shorter",
    ),
    "AcrobotMF3": SuiteChain(
        "Acrobot-v1",
        ({"LINK_MASS_2": 0.7, "LINK_LENGTH_1": 0.8, "frame_skip": 2}, {"LINK_MASS_2": 0.85}, {}),
        "second link 30 % lighter, first 20 % shorter, actions held twice; then 15 % lighter",
    ),
    "PendulumMF": SuiteChain(
        "Pendulum-v1",
        ({"g": 8.0, "m": 0.8}, {}),
        "gravity and mass 20 % lower",
    ),
    "PendulumMF3": SuiteChain(
        "Pendulum-v1",
        ({"g": 8.0, "m": 0.8}, {"g": 9.0, "obs_noise": 0.02}, {}),
        "gravity and mass 20 % lower; then gravity 10 % lower with sensor noise 0.02",
    ),
    "HalfCheetahMF": SuiteChain(
        "HalfCheetah-v5",
        ({"friction": 0.5, "gravity": -4.905}, {}),
        "half the friction and half the gravity",
    ),
    "HopperMF": SuiteChain(
        "Hopper-v5",
        ({"mass": 1.5}, {}),
        "every body 1.5x heavier",
    ),
}


def make_suite_chain(suite_name: str, **chain_kwargs: Any) -> MultiFidelityEnv:
    """The suite's chain ``suite_name`` (a key of `SUITE`).

    Args:
        suite_name: E.g. ``"CartPoleMF"``.
        **chain_kwargs: Passed to [`shifted_chain`][mf_gym.shift.shifted_chain] (e.g. ``costs``).

    Raises:
        KeyError: For a name not in the suite (the message lists them).
    """
    if suite_name not in SUITE:
        raise KeyError(f"no suite chain {suite_name!r}; the suite has: {', '.join(SUITE)}")
    entry = SUITE[suite_name]
    chain_kwargs.setdefault("costs", (1.0, 100.0) if len(entry.levels) == 2 else (1.0, 10.0, 100.0))
    return shifted_chain(entry.env_id, entry.levels, **chain_kwargs)
