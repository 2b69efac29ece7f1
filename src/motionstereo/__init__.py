"""motionstereo: dense depth from one camera over a moving conveyor belt (motion stereo).

From Python (see docs/python.md)::

    import motionstereo
    rec = motionstereo.reconstruct("clip.mp4", camera="camera.yaml", belt="belt.yaml")
    print(rec.tracks)

``motionstereo.reconstruct`` is also the name of the subpackage of reconstruction stages
(``motionstereo.reconstruct.model_files``...): the import system binds that subpackage to
the attribute whenever it is imported, so a plain function of that name would be replaced
by a module. The subpackage is therefore made callable instead: calling it calls
:func:`motionstereo.api.reconstruct`, and its submodules stay where they are.

Importing this package loads only the standard library; the pipeline, OpenCV and pandas
are imported by the calls that need them.
"""

from __future__ import annotations

import types
from typing import Any

from motionstereo import log as _log  # the package logger's NullHandler  # noqa: F401
from motionstereo import reconstruct as _reconstruct_package  # an empty __init__: cheap
from motionstereo.api import PairView, Reconstruction, reconstruct_binocular
from motionstereo.api import reconstruct as _reconstruct
from motionstereo.errors import InputError

__version__ = "0.1.0"
__all__ = ["InputError", "PairView", "Reconstruction", "__version__", "reconstruct",
           "reconstruct_binocular"]


class _CallablePackage(types.ModuleType):
    """The ``motionstereo.reconstruct`` subpackage, callable as
    :func:`motionstereo.api.reconstruct`."""

    def __call__(self, *args: Any, **kwargs: Any) -> Reconstruction:
        return _reconstruct(*args, **kwargs)


_reconstruct_package.__class__ = _CallablePackage
reconstruct = _reconstruct_package
