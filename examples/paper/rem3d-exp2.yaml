# The study's Experiment 2 on rem3d: retrain every new best vs retrain end at
# budgets per design 0.5, 0.25 and 0.1. One retrain_every_new_best run also
# yields the study's reconstructed retrain_end curve:
#   coopt report runs/paper-rem3d-exp2 --reconstruct-retrain-end
name: paper-rem3d-exp2
problem: rem3d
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
# The study varies its random generation before selecting (modular_er/ea/single.py:101-119).
search_params: {select_initial: false}
# The study code trains the controllers with nevergrad TwoPointsDE (modular_er/eval.py:287-289;
# its text says CMA-ES).
learner: de
# The study mutates once, so a child can equal its parent (coopt redraws by default).
problem_params: {force_change: false}
