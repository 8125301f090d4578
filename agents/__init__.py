"""Exploration agents for gpocc-env: scripted walkers, SB3 training / evaluation, the comparison of policies.

- :mod:`agents.scripted`: random walk, forward-until-blocked-then-turn, frontier explorer, waypoint
  replay (``reset(seed)`` / ``act(observation, info)``), :class:`~agents.scripted.VectorAgents` for vector envs.
- :mod:`agents.evaluation`: :func:`~agents.evaluation.run_scripted_eval` (coverage over steps, collisions,
  IoU / mIoU), Markdown tables, plots, videos; CLI ``python -m agents.evaluation.cli``.
- :mod:`agents.sb3`: :func:`~agents.sb3.train.train_policy` (PPO or any SB3 algorithm, ``MultiInputPolicy``
  with :class:`~agents.sb3.features.ExploreFeaturesExtractor`), CLIs ``python -m agents.sb3.train_cli`` and
  ``python -m agents.sb3.evaluate``.
- :mod:`agents.env_factory`: :class:`~agents.env_factory.EnvSpec` (images, keys, mapper, reward preset)
  and the scene pools every consumer builds its envs from.
"""
