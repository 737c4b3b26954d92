"""setuptools reads ``cffi_modules`` only from here; everything else is in pyproject.toml.

coopt's one compiled module is rem2d's episode loop on pymunk (envs/rem2d/native.py).
"""

from setuptools import setup

setup(cffi_modules=["envs/rem2d/native.py:ffibuilder"])
