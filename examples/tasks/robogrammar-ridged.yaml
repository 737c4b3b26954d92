# RoboGrammar's RidgedTerrainTask (examples/design_search/tasks.py: 20 ridges about 1 m apart, each
# 2 cm higher than the last) instead of the study's flat floor, with quick-robogrammar.yaml's small
# per-design budgets: the study's four strategies, a few minutes on 2 cores. Every task of tasks.py
# is a problem_params.task (docs/tasks.md).
name: tasks-robogrammar-ridged
problem: robogrammar
total_steps: 4096
seeds: 2
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
problem_params: {task: RidgedTerrainTask, quantity: 16, length: 32}
learner_params: {first_samples: 64}
