"""Helpers for code that runs on float and on AutoDiffXd (object) arrays alike."""

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractValue


def is_autodiff(x):
    """True when x is an AutoDiffXd scalar or an object array of them."""
    if isinstance(x, AutoDiffXd):
        return True
    return isinstance(x, np.ndarray) and x.dtype == object


def values_of(x):
    """Float values of x (float, AutoDiffXd, or arrays of either), same shape."""
    if isinstance(x, AutoDiffXd):
        return x.value()
    x = np.asarray(x)
    if x.dtype == object:
        return np.reshape(ExtractValue(x.reshape(-1)), x.shape)
    return x
