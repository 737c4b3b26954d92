# reproduce-rem2d's retrain_every_new_best again with retrain_seed: fresh: the same seeds
# search the same designs row for row; only the retrains are trained from independent
# seeds, and they give the reconstructed retrain end (coopt's and the study's way).
# (retrain_end itself is left out to fit the machine.) examples/reproduce/table.py puts
# the two experiments side by side.
name: reproduce-rem2d-fresh
problem: rem2d
total_steps: 1000000
seeds: 3
retrain_seed: fresh
strategies:
  - {name: retrain_every_new_best, budget_per_design: 0.25}
# The study mutates once, so a child can equal its parent (coopt redraws by default).
problem_params: {force_change: false}
