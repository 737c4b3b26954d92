"""gym-rem 3D: modular cube-and-servo robots in pybullet (see :mod:`envs.rem3d.problem`)."""
