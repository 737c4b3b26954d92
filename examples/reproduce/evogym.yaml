# The study's Experiment 1 on Evogym Walker-v0 at the study's per-design budget (1000 PPO
# updates x 128 steps, ~138,600 steps with evaluations) and population (25), with
# retrain_seed: search. Reduced from 8e6 to 1e6 steps per run and from 60 to 3 seeds.
# NOT run on the 2-core machine the README's numbers come from: it costs about 10
# core-hours (PPO ~390 steps/s per core); bash examples/reproduce/run.sh evogym on a cluster.
name: reproduce-evogym
problem: evogym
total_steps: 1000000
seeds: 3
retrain_seed: search
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
