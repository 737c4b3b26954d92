# Comparisons that resolve (issue 22) on gym-rem 2D with the study's own physics (Box2D, the
# default engine) and its mutation (force_change: false), at 10 seeds and 1e6 steps per run: the
# largest that fits this 2-core machine beside other work (the README's reproduction runs this
# scale at 3 seeds; the study ran 8e6, which rem2d-pymunk.yaml approximates). Driven with the other
# rem2d-box2d-*.yaml specs by
#   .venv/bin/python benchmarks/strategies.py examples/evidence/rem2d-box2d*.yaml --out runs/evidence
name: evidence-rem2d-box2d
problem: rem2d
total_steps: 1000000
seeds: 10
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
  - {name: successive_halving, budget_per_design: 0.25, eta: 3}
problem_params: {force_change: false}
