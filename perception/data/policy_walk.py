"""The walk of a trained exploration policy: the camera poses a saved SB3 policy walks in a data set's scene.

Active data (``DatasetConfig(walk="policy")``): the occupancy model learns from the views an
exploration policy chooses instead of those of the scripted walk (:mod:`perception.data.walk`).
:func:`policy_walk` returns the poses in the scripted walk's convention, and
:func:`perception.data.sequence.build_sequence` renders them and their ground truth as it renders
the scripted ones, so both data sets have the same keys, cameras and ground truth.

How a sequence is walked:

- the env is the one the policy was trained in (the run's ``train_config.json`` env spec:
  observation keys, image size, mapper; a relative mapper checkpoint path is read from the working
  folder, as in training), given the sequence's scene and, as its start, the
  scripted walk's start pose of that sequence (:func:`perception.data.walk.start_pose`, drawn from
  the same stream), so that the two data sets of one config differ only by the walk;
- the policy sees what it saw in training: the env's level camera at the env's camera height.
  The data set's frames are rendered at the agent's poses with the data set's camera height and
  its per-sequence pitch (``pitch_deg_range``, or a domain randomisation's draws) and its own
  camera (``image_size``, ``hfov_deg``, 20 m far plane): with the defaults the height is the same
  (1.5 m) and the pitch differs (the env's 0 vs the data set's -20..0 deg);
- actions are drawn from the policy's distribution with the sequence's generator
  (``policy_actions="sample"``, the default: a trained PPO policy acts by sampling, and a
  deterministic one can loop on a few poses), or its most likely action (``"deterministic"``);
- ``(frames_per_sequence - 1) * frames_between`` env steps, a pose kept every ``frames_between``
  steps from the start's; the episode's own end (a task's termination) is ignored: only the views
  matter here. The env's reward is set to coverage only and its info metrics off (the policy does
  not observe them, and the learned mapper's IoU would cost a pass per step).

The policy and the env run on one torch thread (restored afterwards), so that a sequence's bytes
do not depend on the thread count. Everything is built inside the calling process (a build worker):
no env, GL context or policy crosses a process.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from agents.env_factory import make_env
from agents.sb3.config import PolicyTrainConfig, train_config_path
from agents.sb3.policy_agent import PolicyAgent
from agents.sb3.policy_io import config_path_for
from gpocc_env.agent import AgentPose
from gpocc_env.core.threads import torch_threads
from gpocc_env.scenes import SemanticScene
from perception.data.walk import WalkConfig, start_pose

if TYPE_CHECKING:  # the config imports this module (its policy checks): no import back at run time
    from perception.data.config import PolicyActions


def check_policy_files(policy: str | Path) -> Path:
    """The absolute path of ``policy`` once its run's files are found (``DatasetConfig.policy``'s checks).

    Raises:
        FileNotFoundError: No ``policy.pt``, no ``policy.json`` beside it, no ``train_config.json``
            in its folder or the one above, or no file at its env's mapper checkpoint.
        ValueError: An SB3 ``.zip`` (its pickles can run code), or a policy without a ``Discrete``
            action space.
    """
    path = Path(os.path.abspath(policy))
    if path.suffix.lower() == ".zip":
        raise ValueError(
            f"DatasetConfig.policy: {path} is an SB3 zip, whose pickles can run code; pass the run's "
            "weights-only policy.pt (agents/sb3/policy_io.py)"
        )
    if not path.is_file():
        raise FileNotFoundError(
            f"DatasetConfig.policy: no file at {path}; pass the policy.pt a training run wrote "
            "(python -m agents.sb3.train_cli)"
        )
    spec_path = config_path_for(path)
    if not spec_path.is_file():
        raise FileNotFoundError(
            f"DatasetConfig.policy: no {spec_path.name} beside {path}; a policy is <name>.pt + <name>.json"
        )
    run_config = train_config_path(path)
    if run_config is None:
        raise FileNotFoundError(
            f"DatasetConfig.policy: no train_config.json in {path.parent} or {path.parent.parent}; "
            "pass a policy.pt inside its training run's folder (its env spec says what the policy sees)"
        )
    env = PolicyTrainConfig.load_json(run_config).env
    if env.mapper_checkpoint is not None and not Path(env.mapper_checkpoint).is_file():
        raise FileNotFoundError(
            f"DatasetConfig.policy: the policy's env ({run_config}) reads the mapper checkpoint "
            f"{env.mapper_checkpoint!r}, not found from {os.getcwd()}; build from the folder the policy "
            "was trained in (a relative path is read from there)"
        )
    import json

    try:
        action_space = json.loads(spec_path.read_text(encoding="utf-8")).get("action_space") or {}
    except (OSError, UnicodeDecodeError, ValueError, AttributeError) as err:
        raise ValueError(f"DatasetConfig.policy: {spec_path} is not a policy config ({err})") from err
    if action_space.get("type") != "Discrete":
        raise ValueError(
            f"DatasetConfig.policy: {path} acts in a {action_space.get('type')!r} action space; the policy "
            "walk takes a policy of a discrete-motion env (Discrete actions)"
        )
    return path


def policy_walk(
    scene: SemanticScene,
    rng: np.random.Generator,
    config: WalkConfig,
    policy: str | Path,
    actions: PolicyActions = "sample",
) -> np.ndarray:
    """Camera poses of the walk of the trained policy ``policy`` in ``scene`` (module docstring).

    Args:
        scene: The sequence's scene (given to the env as it is: a randomised scene stays randomised).
        rng: The sequence's generator: the start pose, the env's reset seed and the sampled actions.
        config: The data set's walk settings (frames, steps between them, the camera's pitch and height).
        policy: A weights-only ``policy.pt`` of a training run (checked by :func:`check_policy_files`).
        actions: ``"sample"`` from the policy's distribution, or its most likely action.

    Returns:
        ``[num_frames, 4, 4]`` float64 OpenCV camera-to-world poses (world frame), as
        :func:`perception.data.walk.scripted_walk` returns them.
    """
    if actions not in ("sample", "deterministic"):
        raise ValueError(f"policy_walk: actions must be 'sample' or 'deterministic', got {actions!r}")
    path = check_policy_files(policy)
    start = start_pose(scene, rng, config)
    reset_seed = int(rng.integers(2**31 - 1))
    steps = (config.num_frames - 1) * config.frames_between
    with torch_threads(1):
        agent = PolicyAgent.load(path, deterministic=actions == "deterministic", name="data-set walk")
        if agent.train_config is None:  # check_policy_files found it: only a race gets here
            raise FileNotFoundError(f"policy_walk: the train_config.json of {path} went away")
        spec = agent.train_config.env
        spec = spec.replace(
            max_episode_steps=max(spec.max_episode_steps, steps + 1), reward="coverage", info_metrics=False
        )
        env = make_env(spec)
        try:
            obs, _ = env.reset(
                seed=reset_seed, options={"scene": scene, "start_pose": (start.x, start.y, start.yaw)}
            )
            explore = env.unwrapped
            poses = [_camera_pose(explore.agent_pose, scene, config)]
            for step in range(1, steps + 1):
                probs = agent.action_probabilities(obs)  # [n_actions]
                if actions == "deterministic":
                    action = int(np.argmax(probs))
                else:
                    action = int(rng.choice(len(probs), p=probs / probs.sum()))
                obs, *_ = env.step(action)
                if step % config.frames_between == 0:
                    poses.append(_camera_pose(explore.agent_pose, scene, config))
        finally:
            env.close()
    return np.stack(poses)


def _camera_pose(pose: AgentPose, scene: SemanticScene, config: WalkConfig) -> np.ndarray:  # [4, 4]
    """The data set's camera on the agent at ``pose``: its heading and place, the data set's pitch and height."""
    return AgentPose(pose.x, pose.y, pose.yaw, config.pitch_rad).camera_pose(
        scene.floor_z, config.camera_height
    )
