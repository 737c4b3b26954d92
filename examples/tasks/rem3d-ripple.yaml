# gym-rem 3D's ModularRipple3D-v0 arena (a rippled heightmap, gym_rem/envs/three/ripple.py) instead
# of the study's flat floor: the study's Experiment 1 (its three configurations) at
# quick-rem3d.yaml's small per-design budgets (16 CMA-ES episodes of 480 steps, 7,680 steps a
# design), 3 seeds, 64,000 steps per run: 8 full-budget designs, fewer than the population of
# 20, so the GA never selects - a random search at this scale. The heightmap is fetched by
# scripts/fetch_gym_rem_heightmaps.py. 32 minutes on 2 cores beside a test suite; docs/tasks.md
# has the measured table.
name: tasks-rem3d-ripple
problem: rem3d
total_steps: 64000
seeds: 3
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
problem_params: {task: ModularRipple3D-v0, quantity: 16, length: 480}
search_params: {population: 20, select_initial: false}
