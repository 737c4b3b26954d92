# gym-rem 2D on upstream's hardcore terrain (gym_rem2D's _generate_terrain with hardcore: stumps,
# pits and stairs, BipedalWalkerHardcore's obstacles) instead of the study's flat generator: the
# study's Experiment 1 (its three configurations) at the study's per-design budget, population and
# tournament, reduced as examples/reproduce/rem2d.yaml is (1e6 steps per run, 3 seeds). 16
# minutes on 2 cores beside other work (load 5-8). docs/tasks.md has the measured table.
name: tasks-rem2d-hardcore
problem: rem2d
total_steps: 1000000
seeds: 3
retrain_seed: search
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
problem_params: {hardcore: true, force_change: false}
