# retrain_end @ 0.25 with learning-curve extrapolation (early_stop: curve), beside beyond-rem3d (a spec lists a
# strategy and budget once, so the variant is its own experiment).
name: beyond-rem3d-curve
problem: rem3d
total_steps: 8000000
seeds: 60
knob: quantity
strategies:
  - {name: retrain_end, budget_per_design: 0.25, early_stop: curve}
# The study's mutation (it mutates once; a child can equal its parent), as the paper presets.
problem_params: {force_change: false}
