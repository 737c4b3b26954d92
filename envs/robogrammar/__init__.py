"""RoboGrammar (Zhao et al., 2020): robots derived from a graph grammar, searched by MCTS, controlled by MPPI.

Modules, in the order data flows through them: ``dot`` (rule files),
``graph`` and ``rewrite`` (graphs and rule application), ``grammar``
(derivations by rule sequences, the shipped grammar), ``robot`` (the
kinematic tree, placement, self-collision), ``simulation`` (the MuJoCo model
and the model-predictive view), ``problem`` (the coopt Problem), ``designs``
(hand-derived reference designs).
"""
