# reproduce-robogrammar's retrain_every_new_best with retrain_seed: fresh. Not run here; see
# robogrammar.yaml. (On the quantity knob an MPPI retrain does not replay its search training
# even with retrain_seed: search: only its 512-sample first update matches.)
name: reproduce-robogrammar-fresh
problem: robogrammar
total_steps: 200000
seeds: 3
retrain_seed: fresh
strategies:
  - {name: retrain_every_new_best, budget_per_design: 0.25}
problem_params: {above_bound: keep}
