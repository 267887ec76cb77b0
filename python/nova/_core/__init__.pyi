"""
NOVA native core: geometry, perception kernels, estimation and control (C++17, Eigen).
"""
from __future__ import annotations
from . import geometry
from . import perception
from . import estimation
from . import control
from . import sim
__all__: list[str] = ['control', 'estimation', 'features', 'geometry', 'perception', 'sim']
__version__: str = '0.1.0'
features: frozenset
