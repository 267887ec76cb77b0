"""NOVA: object-centric onboard autonomy for quadrotors that follow a moving target.

The native core lives in :mod:`nova._core` (C++17, Eigen); this package holds the typed configuration, the
orchestration around the neural models and the command-line tools.
"""

from nova import _core
from nova.config import ConfigError, NovaConfig, load_config

__version__ = getattr(_core, "__version__", "0.0.0")

__all__ = ["ConfigError", "NovaConfig", "__version__", "load_config"]
