# single_phase @ 1 with the study's own early stopping (early_stop: gesp), as its code runs
# it (its "proposedmethod" experiments; the paper does not describe them), with its constants
# as the defaults of early_stop_params: a grace of 0.001 and a cap of 0.05 of total_steps.
# GESP: a training stops when its best so far is below that of the best earlier training that
# was not stopped, at the same progress point.
# Beside beyond-rem2d (a spec lists a strategy and budget once, so the variant is its own
# experiment). How it differs from the study's runs, where a design had no allowance but the
# cap: docs/differences.md.
name: beyond-rem2d-gesp
problem: rem2d
total_steps: 8000000
seeds: 60
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0, early_stop: gesp}
# The study's mutation (it mutates once; a child can equal its parent), as the paper presets.
problem_params: {force_change: false}
