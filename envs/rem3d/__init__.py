"""gym-rem 3D: modular cube-and-servo robots in pybullet (see :mod:`coopt.envs.rem3d.problem`)."""
