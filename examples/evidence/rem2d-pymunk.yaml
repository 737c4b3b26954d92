# Comparisons that resolve (issue 22) on gym-rem 2D with engine: pymunk, an approximation of the
# study's Box2D (about 5x faster; Spearman 0.83 against the study's env over 120 designs), at the
# study's own 8e6 steps per run, so its GA runs several full-budget generations, and 10 seeds.
# The study's mutation (force_change: false). Driven with the other rem2d-pymunk-*.yaml specs by
#   .venv/bin/python benchmarks/strategies.py examples/evidence/rem2d-pymunk*.yaml --out runs/evidence
name: evidence-rem2d-pymunk
problem: rem2d
total_steps: 8000000
seeds: 10
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
  - {name: successive_halving, budget_per_design: 0.25, eta: 3}
problem_params: {engine: pymunk, force_change: false}
