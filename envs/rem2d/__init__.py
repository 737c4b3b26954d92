"""gym-rem 2D on pymunk: modular 2D robots (rectangles and circles) on rough terrain.

Modules, one job each: ``design`` (tree encoding, sampling, mutation,
validation), ``terrain`` (the fixed rough ground), ``geometry`` (where modules
spawn), ``world`` (pymunk assembly), ``controller`` (sinusoid targets),
``episode`` (the step loop and instability check), ``problem`` (the coopt
Problem).
"""

from coopt.envs.rem2d.problem import Rem2DProblem

__all__ = ["Rem2DProblem"]
