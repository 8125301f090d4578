"""Free-running rollouts: each worker steps its own env with its own copy of the policy.

SB3's on-policy algorithms collect in lockstep: every step the learner runs the policy on all the
workers' observations, sends the actions, and waits for the slowest worker's env step. With the
learned mapper a step is bimodal (a few ms, or 130-190 ms on a keyframe:
benchmarks/results/agents.md, "PPO training throughput with the learned mapper"), so a worker
waits on the other's keyframes and on the learner's inference; two free-running env processes give
1.80x one, two lockstep workers 1.37x.

Here each worker holds the env and a copy of the policy, receives the learner's weights at the
start of a rollout, and collects its ``n_steps`` on its own (sampling its actions, bootstrapping
truncated episodes with ``gamma * V(terminal observation)`` as SB3 does); the learner then fills its
rollout buffer from the segments, computes GAE, and runs the algorithm's own update. The update is
unchanged: the same weights act during a rollout as in SB3's collection, only the random numbers
of the action samples come from each worker's generator instead of the learner's.

:class:`FreeRunningVecEnv` is also a plain ``VecEnv`` (``step`` sends the actions to the workers),
so any SB3 algorithm runs on it; :func:`free_running` gives an on-policy algorithm class the
collection above. Callbacks see every step after the segments arrive (``on_step`` once per vector
step, with that step's ``rewards``, ``dones`` and ``infos``), so a time limit or a checkpoint acts at
the end of a rollout rather than within it.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper, VecEnvIndices


@dataclass
class Segment:
    """One worker's ``n`` steps of a rollout (what SB3's collection adds to the buffer for one env).

    Attributes:
        observations: Each key ``[n, *shape]`` (a ``Box`` space: the key ``""``).
        actions: ``[n, *action_shape]`` (``[n, 1]`` for ``Discrete``).
        rewards: ``[n]``, truncated steps already bootstrapped.
        episode_starts: ``[n]``: whether step ``t``'s observation starts an episode.
        values: ``[n]`` the policy's value of each observation.
        log_probs: ``[n]`` of each action.
        dones: ``[n]`` of each step.
        infos: ``n`` dicts, each the step's ``episode`` / ``is_success`` entries only.
        last_value: The value of the observation after the last step.
    """

    observations: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    episode_starts: np.ndarray
    values: np.ndarray
    log_probs: np.ndarray
    dones: np.ndarray
    infos: list[dict[str, Any]]
    last_value: float


_KEPT_INFO = ("episode", "is_success")


def _collect(venv: DummyVecEnv, policy: Any, obs: Any, start: bool, n: int, gamma: float) -> tuple:
    """SB3's ``collect_rollouts`` loop for one env (on_policy_algorithm.py, stable-baselines3 2.x)."""
    import torch

    keys = list(obs) if isinstance(obs, dict) else [""]
    store: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    actions, rewards, starts, values, log_probs, dones, infos = [], [], [], [], [], [], []
    for _ in range(n):
        with torch.no_grad():
            action, value, log_prob = policy(policy.obs_to_tensor(obs)[0])
        action = action.cpu().numpy()
        new_obs, reward, done, info = venv.step(action)
        if done[0] and info[0].get("terminal_observation") is not None and info[0].get("TimeLimit.truncated"):
            with torch.no_grad():
                terminal = policy.predict_values(policy.obs_to_tensor(info[0]["terminal_observation"])[0])
            reward = reward + gamma * float(terminal[0, 0])
        for k in keys:
            store[k].append((obs[k] if k else obs)[0])
        if isinstance(venv.action_space, gym.spaces.Discrete):
            action = action.reshape(-1, 1)
        actions.append(action[0])
        rewards.append(float(reward[0]))
        starts.append(start)
        values.append(float(value[0, 0]))
        log_probs.append(float(log_prob[0]))
        dones.append(bool(done[0]))
        infos.append({k: info[0][k] for k in _KEPT_INFO if k in info[0]})
        obs, start = new_obs, bool(done[0])
    with torch.no_grad():
        last_value = float(policy.predict_values(policy.obs_to_tensor(obs)[0])[0, 0])
    segment = Segment(
        {k: np.stack(v) for k, v in store.items()},
        np.stack(actions),
        np.asarray(rewards, dtype=np.float32),
        np.asarray(starts, dtype=np.float32),
        np.asarray(values, dtype=np.float32),
        np.asarray(log_probs, dtype=np.float32),
        np.asarray(dones),
        infos,
        last_value,
    )
    return segment, obs, start


def _worker(remote: Any, parent_remote: Any, env_fn: CloudpickleWrapper, torch_threads: int) -> None:
    """A worker's loop: build the env, then answer the learner's commands until ``close``."""
    import torch

    parent_remote.close()
    torch.set_num_threads(torch_threads)
    try:
        venv = DummyVecEnv([env_fn.var])  # SB3's auto-reset, terminal_observation and TimeLimit.truncated
    except Exception as exc:  # the learner's first command ("spaces") raises it
        remote.recv()
        remote.send(exc)
        remote.close()
        return
    policy, obs, start = None, None, True
    while True:
        try:
            cmd, data = remote.recv()
        except (EOFError, KeyboardInterrupt):
            break
        if cmd == "close":
            venv.close()
            remote.close()
            break
        try:
            policy, obs, start = _serve(remote, venv, cmd, data, policy, obs, start)
        except Exception as exc:  # the learner raises it (a worker that died would leave it waiting)
            remote.send(exc)


def _serve(remote: Any, venv: DummyVecEnv, cmd: str, data: Any, policy: Any, obs: Any, start: bool) -> tuple:
    """Answer one command of the learner; returns the worker's (policy, observation, episode start)."""
    import torch

    reply: Any
    if cmd == "reset":
        if data[0] is not None:  # VecEnv.seed(None) would draw a random seed
            venv.seed(data[0])
        venv.set_options(data[1])
        obs, start = venv.reset(), True
        reply = obs
    elif cmd == "step":
        reply = venv.step(data)
        obs, start = reply[0], bool(reply[2][0])
    elif cmd == "policy":  # a copy of the learner's policy; its weights come with each collect
        policy = data.var
        policy.set_training_mode(False)
        reply = True
    elif cmd == "collect":
        state, n, gamma, seed = data
        policy.load_state_dict(state)
        torch.manual_seed(seed)
        reply, obs, start = _collect(venv, policy, obs, start, n, gamma)
    elif cmd == "spaces":
        reply = (venv.observation_space, venv.action_space)
    elif cmd == "get_attr":
        reply = venv.get_attr(data)
    elif cmd == "set_attr":
        reply = venv.set_attr(*data)
    elif cmd == "env_method":
        reply = venv.env_method(data[0], *data[1], **data[2])
    elif cmd == "is_wrapped":
        reply = venv.env_is_wrapped(data)
    else:
        raise NotImplementedError(f"FreeRunningVecEnv worker: unknown command {cmd!r}")
    remote.send(reply)
    return policy, obs, start


class FreeRunningVecEnv(VecEnv):
    """Worker processes that each hold one env and, once given one, a copy of the policy.

    Args:
        env_fns: One function per worker that builds its env (called in the worker).
        start_method: ``multiprocessing`` start method (default: ``forkserver`` where available, as SB3).
        torch_threads: Torch threads of each worker (one: the workers share the cores).
    """

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gym.Env]],
        start_method: str | None = None,
        torch_threads: int = 1,
    ) -> None:
        if not env_fns:
            raise ValueError("FreeRunningVecEnv: env_fns must not be empty")
        method = start_method or ("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
        ctx = mp.get_context(method)
        self.remotes, work_remotes = zip(*[ctx.Pipe() for _ in env_fns], strict=True)
        self.processes = []
        for work, remote, fn in zip(work_remotes, self.remotes, env_fns, strict=True):
            args = (work, remote, CloudpickleWrapper(fn), torch_threads)
            proc = ctx.Process(target=_worker, args=args, daemon=True)
            proc.start()
            self.processes.append(proc)
            work.close()
        self.closed = False
        try:
            obs_space, act_space = self._all("spaces", [None] * len(env_fns))[0]
        except BaseException:  # a worker could not build its env: stop the others too
            for proc in self.processes:
                proc.terminate()
            raise
        super().__init__(len(env_fns), obs_space, act_space)
        self.has_policy = False

    def _call(self, index: int, cmd: str, data: Any) -> Any:
        self.remotes[index].send((cmd, data))
        out = self.remotes[index].recv()
        if isinstance(out, Exception):
            raise out
        return out

    def _all(self, cmd: str, data: Sequence[Any]) -> list[Any]:
        for remote, d in zip(self.remotes, data, strict=True):
            remote.send((cmd, d))
        return self._replies()

    def _replies(self) -> list[Any]:
        """Every worker's reply (all of them, so that none is left in a pipe); a worker's error is raised."""
        out = [remote.recv() for remote in self.remotes]
        for o in out:
            if isinstance(o, Exception):
                raise o
        return out

    def _stack(self, per_env: Sequence[Any]) -> Any:  # each [1, ...] -> [n_envs, ...]
        if isinstance(per_env[0], dict):
            return {k: np.concatenate([o[k] for o in per_env]) for k in per_env[0]}
        return np.concatenate(per_env)

    # --- VecEnv ---------------------------------------------------------------------------------
    def reset(self) -> Any:
        obs = self._all("reset", [(s, o) for s, o in zip(self._seeds, self._options, strict=True)])
        self._reset_seeds()
        self._reset_options()
        return self._stack(obs)

    def step_async(self, actions: np.ndarray) -> None:
        for remote, action in zip(self.remotes, actions, strict=True):
            remote.send(("step", np.asarray(action)[None]))

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = zip(*self._replies(), strict=True)
        return self._stack(obs), np.concatenate(rewards), np.concatenate(dones), [i[0] for i in infos]

    def close(self) -> None:
        if self.closed:
            return
        for remote in self.remotes:
            remote.send(("close", None))
        for proc in self.processes:
            proc.join()
        self.closed = True

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [self._call(i, "get_attr", attr_name)[0] for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for i in self._get_indices(indices):
            self._call(i, "set_attr", (attr_name, value))

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        return [
            self._call(i, "env_method", (method_name, method_args, method_kwargs))[0]
            for i in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [self._call(i, "is_wrapped", wrapper_class)[0] for i in self._get_indices(indices)]

    # --- free-running collection ----------------------------------------------------------------
    def set_policy(self, policy: Any) -> None:
        """Give every worker a copy of ``policy`` (its class and architecture; weights come per rollout)."""
        self._all("policy", [CloudpickleWrapper(policy)] * self.num_envs)
        self.has_policy = True

    def collect(
        self, state: dict[str, Any], n_steps: int, gamma: float, seeds: Sequence[int]
    ) -> list[Segment]:
        """Each worker loads ``state``, seeds its sampler with ``seeds[i]`` and runs ``n_steps`` on its own."""
        if not self.has_policy:
            raise RuntimeError("FreeRunningVecEnv.collect: call set_policy(policy) first")
        return self._all("collect", [(state, n_steps, gamma, int(s)) for s in seeds])


class _FreeRunningCollection:
    """``collect_rollouts`` of an SB3 on-policy algorithm over :class:`FreeRunningVecEnv` (module docstring)."""

    def collect_rollouts(self, env: Any, callback: Any, rollout_buffer: Any, n_rollout_steps: int) -> bool:
        import torch

        if not isinstance(env, FreeRunningVecEnv):
            raise TypeError(
                f"free-running collection needs the FreeRunningVecEnv itself, got {type(env).__name__}: SB3 "
                "wraps an env whose images are channel-last (wrap them channel-first inside the worker's env, "
                "agents.env_factory.ChannelsFirstImages)"
            )
        if not env.has_policy:
            env.set_policy(self.policy)
            self._worker_seeds = np.random.default_rng(self.seed)
        self.policy.set_training_mode(False)
        rollout_buffer.reset()
        callback.on_rollout_start()
        state = {k: v.detach().cpu() for k, v in self.policy.state_dict().items()}
        segments = env.collect(
            state, n_rollout_steps, self.gamma, self._worker_seeds.integers(2**31, size=env.num_envs)
        )
        keys = list(segments[0].observations)
        dones = np.zeros(env.num_envs, dtype=bool)
        for t in range(n_rollout_steps):
            self.num_timesteps += env.num_envs
            rewards = np.array([s.rewards[t] for s in segments], dtype=np.float32)
            dones = np.array([s.dones[t] for s in segments])
            infos = [s.infos[t] for s in segments]
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            obs = {k: np.stack([s.observations[k][t] for s in segments]) for k in keys}
            rollout_buffer.add(
                obs if keys != [""] else obs[""],
                np.stack([s.actions[t] for s in segments]),
                rewards,
                np.array([s.episode_starts[t] for s in segments], dtype=np.float32),
                torch.tensor([[s.values[t]] for s in segments]),
                torch.tensor([s.log_probs[t] for s in segments]),
            )
        self._last_episode_starts = dones
        last_values = torch.tensor([[s.last_value] for s in segments])
        rollout_buffer.compute_returns_and_advantage(last_values=last_values, dones=dones)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True


_CLASSES: dict[type, type] = {}


def free_running(algo: type) -> type:
    """``algo`` (an SB3 on-policy class: ``PPO``, ``A2C``) collecting with :class:`FreeRunningVecEnv`'s workers.

    The class keeps ``algo``'s name: its update, hyper-parameters and saved files are ``algo``'s (a
    policy file names ``PPO``; ``PPO.load`` reads its zip); only the collection differs.
    """
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    if not (isinstance(algo, type) and issubclass(algo, OnPolicyAlgorithm)):
        raise ValueError(
            f"free_running: {getattr(algo, '__name__', algo)!r} is not an SB3 on-policy algorithm"
        )
    if algo not in _CLASSES:
        cls = type(algo.__name__, (_FreeRunningCollection, algo), {"__module__": __name__})
        cls.__qualname__ = f"free_running({algo.__name__})"
        _CLASSES[algo] = cls
    return _CLASSES[algo]
