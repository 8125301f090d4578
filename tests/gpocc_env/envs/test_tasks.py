"""Tasks: the default keeps the env's reward and termination; a second task is a small class and an id."""

from __future__ import annotations

import gymnasium as gym
import pytest

from gpocc_env.envs.config import ExploreConfig, RewardConfig
from gpocc_env.envs.coverage import CoverageStats
from gpocc_env.envs.explore import ExploreEnv
from gpocc_env.envs.tasks import CoverageTargetTask, ExploreTask, StepOutcome, Task, make_task
from tests.gpocc_env.envs.conftest import small_kwargs


def _outcome(ratio: float, m2: float = 0.0, **kw) -> StepOutcome:
    return StepOutcome(CoverageStats(m2, ratio, 0.0), **kw)


def test_explore_task_is_the_reward_config_and_coverage_target():
    task = make_task("explore", ExploreConfig(coverage_target=0.5, reward=RewardConfig(step=0.01)))
    assert isinstance(task, ExploreTask) and not task.needs_scene_iou
    task.reset(_outcome(0.0, 1.0))
    terms, done = task.step(_outcome(0.2, 3.0))
    assert terms == pytest.approx({"coverage": 0.02 * 2.0, "step": -0.01}) and not done
    assert task.step(_outcome(0.5, 5.0))[1]  # the target ends the episode
    assert task.step(_outcome(0.0, 5.0, stopped=True))[1]  # so does stop


def test_the_embodied_term_pays_the_gain_of_the_observed_iou():
    task = make_task("explore", ExploreConfig(reward=RewardConfig(coverage=0.0, embodied=50.0)))
    assert task.needs_embodied_iou and not task.needs_scene_iou
    task.reset(_outcome(0.0, embodied_iou=0.8))
    assert task.step(_outcome(0.1, embodied_iou=0.7))[0] == pytest.approx({"embodied": -5.0})
    assert task.step(_outcome(0.1, embodied_iou=0.75))[0] == pytest.approx({"embodied": 2.5})
    with pytest.raises(ValueError, match="embodied term is on"):
        task.step(_outcome(0.1))


def test_coverage_target_task_rewards_success_once_and_ends():
    task = CoverageTargetTask(target=0.3, success=2.0, step_cost=0.1)
    task.reset(_outcome(0.0))
    assert task.step(_outcome(0.1)) == ({"success": 0.0, "step": -0.1}, False)
    assert task.step(_outcome(0.3)) == ({"success": 2.0, "step": -0.1}, True)
    with pytest.raises(ValueError, match="target"):
        CoverageTargetTask(target=1.5)


def test_unknown_tasks_and_kwargs_are_clear_errors():
    cfg = ExploreConfig()
    with pytest.raises(ValueError, match=r"unknown task 'tour'.*coverage_target.*explore"):
        make_task("tour", cfg)
    with pytest.raises(ValueError, match=r"task_kwargs.*coverage_target"):
        make_task("coverage_target", cfg, {"targt": 0.5})
    with pytest.raises(ValueError, match="takes no task_kwargs"):
        make_task("explore", cfg, {"target": 0.5})


def test_the_coverage_target_variant_is_registered_with_kwargs():
    spec = gym.spec("GPOcc/ExploreCoverageTarget-v0")
    assert spec.kwargs == {"task": "coverage_target"} and spec.max_episode_steps == 500
    env = gym.make("GPOcc/ExploreCoverageTarget-v0", task_kwargs={"target": 0.02}, **small_kwargs())
    assert isinstance(env.unwrapped.task, CoverageTargetTask) and env.unwrapped.task.target == 0.02
    env.reset(seed=0)
    rewards, done = [], False
    for _ in range(40):
        _, reward, done, _, info = env.step(env.action_space.sample())
        rewards.append(reward)
        if done:
            break
    assert done and info["explored_ratio"] >= 0.02 and info["reward_terms"]["success"] == 1.0
    assert rewards[-1] == pytest.approx(1.0 - 0.01) and all(r == pytest.approx(-0.01) for r in rewards[:-1])
    env.close()


def test_a_task_object_is_used_as_is():
    class StepCount(Task):
        def reset(self, start: StepOutcome) -> None:
            self.seen = [start.steps]

        def step(self, outcome: StepOutcome) -> tuple[dict[str, float], bool]:
            self.seen.append(outcome.steps)
            return {"steps": float(outcome.steps)}, outcome.steps >= 3

    task = StepCount()
    env = ExploreEnv(**small_kwargs(task=task))
    env.reset(seed=0)
    results = [env.step(0) for _ in range(3)]
    assert task.seen == [0, 1, 2, 3] and [r[1] for r in results] == [1.0, 2.0, 3.0] and results[-1][2]
    env.close()
