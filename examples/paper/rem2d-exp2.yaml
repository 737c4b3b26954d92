# The study's Experiment 2 on rem2d: retrain every new best vs retrain end at
# budgets per design 0.5, 0.25 and 0.1. One retrain_every_new_best run also
# yields the study's reconstructed retrain_end curve:
#   coopt report runs/paper-rem2d-exp2 --reconstruct-retrain-end
name: paper-rem2d-exp2
problem: rem2d
total_steps: 8000000
seeds: 60
knob: quantity
strategies:
  - {name: retrain_every_new_best, budget_per_design: 0.5}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.1}
  - {name: retrain_end, budget_per_design: 0.5}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.1}
# The study mutates once, so a child can equal its parent (coopt redraws by default).
problem_params: {force_change: false}
