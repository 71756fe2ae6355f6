"""Reinforcement-learning environments of the flock (the ``rl`` extra: PettingZoo, Gymnasium).

Nothing is imported here (PettingZoo and Gymnasium are optional); import the environment:

- :mod:`avtflock.envs.flock_v0` — the PettingZoo ``ParallelEnv`` (``parallel_env``, ``env``
  for the AEC form, :class:`~avtflock.envs.flock_v0.FlockEnv`) with one agent per robot, and
  the Gymnasium single-robot wrapper :class:`~avtflock.envs.flock_v0.SingleRobotEnv`.

``_observe``, ``_reward`` and ``_render`` (private) build the observations, the rewards and
terminations, and the rendered frame.
"""
