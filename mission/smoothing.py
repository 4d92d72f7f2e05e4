"""The paper's alpha-beta smoothing of a stroke, with filterpy's g-h filter and real time steps.

The pen position (u, v) is tracked as one complex number u + i·v, so one scalar
`filterpy.gh.GHFilter` filters both axes at once (the g-h update is linear, the axes do not
mix) at the cost of a scalar update per sample. The filter's `dt` is set to each real time step
before its update; samples that share a timestamp update the position only (h = 0).
The filter starts at the first sample, at rest.
"""

from __future__ import annotations

import numpy as np
from filterpy.gh import GHFilter

from mission.errors import DrawingError

_TINY_DT_S = 1e-9


def alpha_beta_smooth(t_s: np.ndarray, values: np.ndarray, alpha: float = 0.7,
                      beta: float | None = None) -> np.ndarray:
    """Filter `values` (N,) or (N, 2) sampled at `t_s` (N,) with gains g=alpha, h=beta.

    beta defaults to the Benedict-Bordner choice alpha² / (2 − alpha) (0.377 for 0.7).
    Returns a new array of the same shape.
    """
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(values, dtype=float)
    if not 0 < alpha <= 1:
        raise DrawingError(f"alpha must be in (0, 1], got {alpha!r}")
    h = alpha * alpha / (2.0 - alpha) if beta is None else float(beta)
    if v.ndim == 1:
        z = v.astype(complex)
    elif v.ndim == 2 and v.shape[1] == 2:
        z = v[:, 0] + 1j * v[:, 1]
    else:
        raise DrawingError(f"values must be (N,) or (N, 2), got {v.shape}")
    if len(z) != len(t):
        raise DrawingError(f"{len(t)} timestamps but {len(z)} values")
    out = np.empty(len(z), dtype=complex)
    if len(z) == 0:
        return v.copy()
    f = GHFilter(x=complex(z[0]), dx=0j, dt=1.0, g=alpha, h=h)
    out[0] = z[0]
    dts = np.diff(t).tolist()
    zs = z.tolist()
    update = f.update
    for i, dt in enumerate(dts, start=1):
        if dt > _TINY_DT_S:
            f.dt = dt
            out[i] = update(zs[i])[0]
        else:
            f.dt = _TINY_DT_S
            out[i] = update(zs[i], h=0.0)[0]
    if v.ndim == 1:
        return out.real.copy()
    return np.column_stack([out.real, out.imag])
