# reproduce-rem3d's two-phase strategies again with retrain_seed: fresh (same seed, same
# searches; only the retrains are trained from independent seeds). Only retrain_every_new_best,
# to fit the machine: its retrains give the reconstructed retrain end.
name: reproduce-rem3d-fresh
problem: rem3d
total_steps: 1300000
seeds: 1
retrain_seed: fresh
strategies:
  - {name: retrain_every_new_best, budget_per_design: 0.25}
problem_params: {force_change: false}
