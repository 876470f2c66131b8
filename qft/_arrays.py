"""Small array helpers shared by the value objects."""

import numpy as np


def readonly(a):
    """A read-only copy of ``a`` (value objects hold immutable arrays)."""
    a = np.array(a)
    a.setflags(write=False)
    return a
