# rem2d-box2d.yaml's setting with coopt's early-stop rule median on the study's best configuration.
name: evidence-rem2d-box2d-median
problem: rem2d
total_steps: 1000000
seeds: 10
knob: quantity
strategies:
  - {name: retrain_end, budget_per_design: 0.25, early_stop: median}
problem_params: {force_change: false}
