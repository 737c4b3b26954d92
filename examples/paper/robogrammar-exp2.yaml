# The study's Experiment 2 on robogrammar: retrain every new best vs retrain end at
# budgets per design 0.5, 0.25 and 0.1. One retrain_every_new_best run also
# yields the study's reconstructed retrain_end curve:
#   coopt report runs/paper-robogrammar-exp2 --reconstruct-retrain-end
name: paper-robogrammar-exp2
problem: robogrammar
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
# The study keeps a result above the bound as the design's fitness (design_search.py@94245f4:186).
problem_params: {above_bound: keep}
