# Beyond the study on gym-rem 2D (issue 13): budgets that follow the evidence, against the
# study's best configuration, at the study's scale (8e6 steps per run, the problem's default
# quantity 64 and length 424, the budget reduced on the quantity knob). Drive it, with
# rem2d-median.yaml, through benchmarks/strategies.py; meant for a cluster at 60 seeds.
name: beyond-rem2d
problem: rem2d
total_steps: 8000000
seeds: 60
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: successive_halving, budget_per_design: 0.25, eta: 3}
  - {name: successive_halving, budget_per_design: 0.1, eta: 3}
# The study's mutation (it mutates once; a child can equal its parent), as the paper presets.
problem_params: {force_change: false}
