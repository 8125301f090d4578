"""The stable-baselines3 algorithm classes by name: what training builds and what a saved policy names.

Apart from :mod:`agents.sb3.train` so that :mod:`agents.sb3.policy_io` (which loads a policy for the
algorithm its file names) does not import the training module.
"""

from __future__ import annotations

#: The on-policy algorithms: their policies get separate pi / vf heads, and they can collect with
#: free-running workers (agents/sb3/free_running.py).
ON_POLICY: tuple[str, ...] = ("PPO", "A2C")


def algorithm_class(name: str) -> type:
    """The stable-baselines3 algorithm class called ``name`` (``PPO``, ``A2C``, ``DQN``, ``SAC``, ...)."""
    import stable_baselines3

    cls = getattr(stable_baselines3, name, None)
    if not isinstance(cls, type):
        known = [n for n in ("A2C", "DDPG", "DQN", "PPO", "SAC", "TD3") if hasattr(stable_baselines3, n)]
        raise ValueError(f"unknown stable-baselines3 algorithm {name!r}; available: {known}")
    return cls
