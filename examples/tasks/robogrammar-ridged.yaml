# RoboGrammar's RidgedTerrainTask (examples/design_search/tasks.py: 20 ridges about 1 m apart, each
# 2 cm higher than the last) instead of the study's flat floor: the study's Experiment 1 (its three
# configurations) at quick-robogrammar.yaml's small per-design budgets (16 MPPI samples, 32 control
# steps), 3 seeds, 32 full-budget designs per run. 26 minutes on 2 cores beside other work (load
# 4-10); docs/tasks.md has the measured table. Every task of tasks.py is a problem_params.task.
name: tasks-robogrammar-ridged
problem: robogrammar
total_steps: 16384
seeds: 3
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
problem_params: {task: RidgedTerrainTask, quantity: 16, length: 32}
learner_params: {first_samples: 64}
