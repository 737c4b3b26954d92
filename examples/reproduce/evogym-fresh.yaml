# reproduce-evogym's retrain_every_new_best with retrain_seed: fresh (same searches, retrains
# from independent seeds). Not run here; see evogym.yaml.
name: reproduce-evogym-fresh
problem: evogym
total_steps: 1000000
seeds: 3
retrain_seed: fresh
strategies:
  - {name: retrain_every_new_best, budget_per_design: 0.25}
