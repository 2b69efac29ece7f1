"""motionstereo: dense depth from one camera over a moving conveyor belt (motion stereo)."""

from motionstereo.errors import InputError

__version__ = "0.1.0"
__all__ = ["InputError", "__version__"]
