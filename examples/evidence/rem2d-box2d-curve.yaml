# rem2d-box2d.yaml's setting with coopt's early-stop rule curve on the study's best configuration.
name: evidence-rem2d-box2d-curve
problem: rem2d
total_steps: 1000000
seeds: 10
knob: quantity
strategies:
  - {name: retrain_end, budget_per_design: 0.25, early_stop: curve}
problem_params: {force_change: false}
