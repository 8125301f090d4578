"""A saved SB3 policy behind the scripted-agent protocol, so that it runs through the same evaluation."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.sb3.config import PolicyTrainConfig, train_config_path
from agents.scripted.base import Observation, ScriptedAgent


class PolicyAgent(ScriptedAgent):
    """Acts with ``model.predict`` on the keys the policy was trained on (``rgb`` made channel-first).

    Args:
        model: A loaded SB3 policy (:func:`agents.sb3.policy_io.load_policy`) or model (``PPO.load(...)``):
            anything with ``observation_space`` and ``predict``.
        deterministic: Take the most likely action (else sample).
        name: Label of the agent in reports.
        train_config: The run's config, when known (its env spec says what the policy expects).
    """

    def __init__(
        self,
        model: Any,
        deterministic: bool = True,
        name: str = "ppo",
        train_config: PolicyTrainConfig | None = None,
    ) -> None:
        super().__init__(None)
        self.model = model
        self.deterministic = deterministic
        self.name = name  # type: ignore[misc]
        self.train_config = train_config
        self.space = model.observation_space.spaces

    @classmethod
    def load(
        cls, path: str | Path, deterministic: bool = True, name: str = "ppo", trust_pickle: bool = False
    ) -> PolicyAgent:
        """Load the policy at ``path``; its run's ``train_config.json`` is read from the same or the parent folder.

        Args:
            path: A weights-only ``policy.pt`` (with its ``policy.json``; :mod:`agents.sb3.policy_io`),
                or an SB3 ``.zip``, which loads only with ``trust_pickle`` (its pickles can run code).
            deterministic: Take the most likely action (else sample).
            name: Label of the agent in reports.
            trust_pickle: Allow an SB3 ``.zip``.

        Raises:
            FileNotFoundError: No file at ``path``.
            PolicyFileError: An SB3 zip without ``trust_pickle``, or not a policy file of this package.
        """
        from agents.sb3.algorithms import algorithm_class
        from agents.sb3.policy_io import load_policy, load_sb3_zip

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"PolicyAgent.load: no saved policy at {path}")
        config_path = train_config_path(path)
        config = None if config_path is None else PolicyTrainConfig.load_json(config_path)
        if path.suffix.lower() == ".zip":
            algo = config.algo if config is not None else "PPO"
            model = load_sb3_zip(algorithm_class(algo), path, trust_pickle, device="cpu")
        else:
            model, _ = load_policy(path)
        return cls(model, deterministic, name, config)

    def _policy_obs(self, observation: Observation) -> dict[str, np.ndarray]:
        out = {}
        for key, space in self.space.items():
            if key not in observation:
                raise KeyError(
                    f"PolicyAgent {self.name!r}: the policy needs observation key {key!r}; the env returns "
                    f"{sorted(observation)} (build the env from the run's EnvSpec)"
                )
            x = np.asarray(observation[key])
            if x.shape != space.shape and x.ndim == 3:
                for axes in ((2, 0, 1), (1, 2, 0)):  # [H, W, C] -> [C, H, W] and back, as in training
                    if tuple(x.shape[a] for a in axes) == space.shape:
                        x = np.ascontiguousarray(np.transpose(x, axes))
                        break
            if x.shape != space.shape:
                raise ValueError(
                    f"PolicyAgent {self.name!r}: observation {key!r} has shape {x.shape}, the policy expects "
                    f"{space.shape} (same image size / map size as in training)"
                )
            out[key] = x
        return out

    def action_probabilities(self, observation: Observation) -> np.ndarray:
        """``[n_actions]`` float64: the policy's action distribution at ``observation`` (a ``Discrete`` action space).

        The distribution :meth:`act` samples from (or takes the mode of), for callers that draw
        the action with their own seeded generator (:mod:`perception.data.policy_walk`).
        """
        import torch

        policy = getattr(self.model, "policy", self.model)  # an SB3 model holds its policy
        obs, _ = policy.obs_to_tensor(self._policy_obs(observation))
        with torch.no_grad():
            dist = policy.get_distribution(obs)
        probs = getattr(dist.distribution, "probs", None)
        if probs is None:
            raise ValueError(
                f"PolicyAgent {self.name!r}: action_probabilities needs a Discrete action space, the policy "
                f"has {type(dist).__name__}"
            )
        return probs.reshape(-1).double().cpu().numpy()

    def act(self, observation: Observation, info: Mapping[str, Any]) -> int:
        action, _ = self.model.predict(self._policy_obs(observation), deterministic=self.deterministic)
        return int(np.asarray(action).reshape(-1)[0])
