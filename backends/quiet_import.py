"""Import an engine module whose C code prints a banner when it is loaded.

pybullet prints its build time on the process's standard error at import; in `btmg` output
(one-line errors, `--json`) that is noise. The C-level stdout and stderr (file descriptors 1
and 2) point at /dev/null for the import, and C's buffers are flushed before they are
restored, so nothing printed during the import surfaces later. Python exceptions are raised
after the descriptors are restored, so a failing import still reports why.
"""

from __future__ import annotations

import ctypes
import importlib
import os
import sys
from types import ModuleType


def import_quietly(name: str) -> ModuleType:
    if name in sys.modules:
        return sys.modules[name]
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in saved:
            os.dup2(devnull, fd)
        try:
            return importlib.import_module(name)
        finally:
            ctypes.CDLL(None).fflush(None)
            for fd, copy in saved.items():
                os.dup2(copy, fd)
    finally:
        os.close(devnull)
        for copy in saved.values():
            os.close(copy)
