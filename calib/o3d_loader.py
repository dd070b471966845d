"""Import Open3D once, after loading libusb from the ``libusb-package`` wheel.

Open3D's Linux wheel links against ``libusb-1.0.so.0``, which a fresh Debian
lacks. The ``libusb-package`` wheel ships the library; loading it globally first
lets the dynamic linker resolve Open3D's dependency without an apt package.
"""

from __future__ import annotations

import ctypes

try:  # pragma: no cover - depends on the platform
    import libusb_package

    _path = libusb_package.get_library_path()
    if _path:
        ctypes.CDLL(str(_path), mode=ctypes.RTLD_GLOBAL)
except (ImportError, OSError):  # pragma: no cover
    pass

import open3d as o3d  # noqa: E402

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)

__all__ = ["o3d"]
