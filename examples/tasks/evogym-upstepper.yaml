# Evogym's UpStepper-v0 (climbing a staircase, evogym/envs/traverse.py) instead of the study's
# Walker-v0: the study's Experiment 1 (its three configurations) at quick-evogym.yaml's small
# per-design budgets (20 PPO updates of 128 steps, a GA population of 10), 3 seeds. 34 minutes
# on 2 cores beside other work (load 3-7); docs/tasks.md has the measured table.
name: tasks-evogym-upstepper
problem: evogym
total_steps: 100000
seeds: 3
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
problem_params: {task: UpStepper-v0, quantity: 20, length: 128}
search_params: {population: 10}
