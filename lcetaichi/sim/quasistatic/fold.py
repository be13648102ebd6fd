"""Where the path ends: the fold, read off the lowest eigenvalue of the last two equilibria.

Near a saddle-node the lowest eigenvalue lambda = omega^2 of the softest mode goes as
sqrt(t_fold - t), so lambda^2 is linear in time and two equilibria on it give the fold.
"""

from __future__ import annotations

import numpy as np

from lcetaichi.sim.quasistatic.options import QuasiStaticOptions


def fold_time(sim, path) -> float:
    """Where the lambda^2 line through the last two equilibria reaches zero [s] (at least the
    last equilibrium's time)."""
    t, lam = sim.time, path.omega2
    if not (np.isfinite(path.omega2_prev) and path.omega2_prev > lam > 0):
        return t
    slope = (lam ** 2 - path.omega2_prev ** 2) / (t - path.t_prev) if t > path.t_prev else 0.0
    return t - lam ** 2 / slope if slope < 0 else t


def at_fold(sim, path, options: QuasiStaticOptions) -> bool:
    """lambda has fallen below options.fold_fraction of the stage's first, or the lambda^2 line
    of a falling lambda reaches zero within options.fold_near_steps minimum steps (a fold
    approached fast: lambda can fall from 0.7 of the first to zero within microseconds)."""
    if not np.isfinite(path.omega2_ref) or path.omega2 < options.fold_fraction * path.omega2_ref:
        return True
    falling = np.isfinite(path.omega2_prev) and path.omega2 < path.omega2_prev
    return bool(falling and fold_time(sim, path) - sim.time
                < options.fold_near_steps * options.min_step_s)


def fold_within_window(sim, path, options: QuasiStaticOptions) -> bool:
    """The lambda^2 line has the fold within options.fold_window_radians of the first mode:
    the dynamics takes it from here (unless this stage's window is off)."""
    return (not path.window_off and at_fold(sim, path, options)
            and fold_time(sim, path) - sim.time < options.fold_window_radians / sim.omega1)
