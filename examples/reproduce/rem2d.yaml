# The study's Experiment 1 on gym-rem 2D at the study's per-design budget (64 CMA-ES
# episodes x 424 steps, charged 64 x 425), its population (100) and tournament (4), on
# the study's Box2D physics and mutation, with retrain_seed: search (the study's). Reduced to fit
# about an hour on 2 cores: 1e6 steps per run instead of 8e6, 3 seeds instead of 60.
# retrain_every_new_best is there for the study's reconstruction (coopt report --as-study).
# The README's "Reproducing the study" has the command and the measured table.
name: reproduce-rem2d
problem: rem2d
total_steps: 1000000
seeds: 3
retrain_seed: search
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
# The study mutates once, so a child can equal its parent (coopt redraws by default).
problem_params: {force_change: false}
