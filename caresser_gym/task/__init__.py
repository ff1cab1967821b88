"""The task: the cognitive sorting exercise and its MDP (Sects. 3, 4 and 5.3).

* :mod:`~caresser_gym.task.exercise`: rules, boards, dynamics, assistance levels (Table 1) and
  patient actions (Table 2).
* :mod:`~caresser_gym.task.mdp`: the state layout, the exact tabular model and the rewards.
* :mod:`~caresser_gym.task.features`: the reward features of Sect. 5.3.
"""
