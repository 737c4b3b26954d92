# reproduce-rem2d's two-phase strategies again with retrain_seed: fresh: the same seeds
# search the same designs row for row; only the retrains are trained from independent
# seeds. examples/reproduce/table.py puts the two side by side.
name: reproduce-rem2d-fresh
problem: rem2d
total_steps: 1000000
seeds: 3
retrain_seed: fresh
strategies:
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
# The study mutates once, so a child can equal its parent (coopt redraws by default).
problem_params: {force_change: false}
