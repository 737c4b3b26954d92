# The study's Experiment 1 on gym-rem 3D at the study's per-design budget (128 DE
# episodes x 4800 steps = 614,400 steps), its population (100), tournament (2),
# crossover (0.05), vary-then-select loop, TwoPointsDE learner and mutation, with
# retrain_seed: search (the study's). Reduced to fit here: 1.3e6 steps per run instead
# of 8e6 (2 full-budget designs, or 8 at 0.25), 1 seed instead of 60 - a point
# estimate, not a distribution. See README "Reproducing the study".
name: reproduce-rem3d
problem: rem3d
total_steps: 1300000
seeds: 1
retrain_seed: search
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
# The study mutates once, so a child can equal its parent (coopt redraws by default).
problem_params: {force_change: false}
