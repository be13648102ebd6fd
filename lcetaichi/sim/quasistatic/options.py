"""The quasi-static solver's tuning: one frozen dataclass, passed as a parameter.

The scene sets what a user chooses (dynamics.cis_step, snap_step_rad, snap_integrator); these
are the solver's own numbers, chosen once and documented here.  A test or a study that needs
other values passes `QuasiStaticOptions(...)` (`lcetaichi.sim.runner.run_scene(...,
solver_options=...)`); nothing reads a module global.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class QuasiStaticOptions:
    # The step's bounds: the largest step as a fraction of the cis lifetime (0.05: 8 % more
    # steps, the same fold and snap), the first step of a stage likewise, the smallest [s].
    # (The step size itself follows dynamics.cis_step, the largest change of any node's cis
    # fraction in one step.)
    max_step_tau: float = 0.1
    first_step_tau: float = 1e-3
    min_step_s: float = 1e-7
    # A step whose equilibrium lies farther than this (fraction of h0, any node) from the last
    # one jumped to another branch: rejected.
    jump_fraction: float = 0.25
    # A fold needs the lowest eigenvalue lambda (omega^2 of the softest mode) below this
    # fraction of the stage's first when the steps fail, or the lambda^2 line (linear in time
    # near a fold) reaching zero within fold_near_steps minimum steps of the last equilibrium ...
    fold_fraction: float = 0.1
    fold_near_steps: int = 10
    # ... or within this many radians of the first mode of the last equilibrium: the snap's
    # dynamics starts there (well inside snap_min_radians, so the strip cannot be taken for
    # settled before the fold has passed).
    fold_window_radians: float = 1.0
    # The nudge along the critical mode at the fold (largest nodal move, fraction of h0).
    nudge_fraction: float = 1e-3
    # During a snap: try Newton every settle_check_radians of the first mode once the kinetic
    # energy has fallen below settle_kinetic of its peak (and at least snap_min_radians after
    # the fold).
    settle_check_radians: float = 5.0
    settle_kinetic: float = 1e-4
    snap_min_radians: float = 10.0
    # The longest a snap may run before the run stops [rad of the first mode]: near a
    # threshold the strip leaves a weak fold slowly (screen 425 um / 85 mW/cm^2 at rows 3 was
    # still accelerating after 400 rad), so ten times the explicit steady stages' limit.
    snap_max_radians: float = 4000.0
    # A generalized-alpha step of the snap moves no node by much more than this fraction of h0.
    snap_move_fraction: float = 0.25
    # Newton failures at a stable state that the dynamics may settle back from in one stage
    # before the run stops (each probe runs the dynamics for at least snap_min_radians).
    max_probes: int = 20
    # Newton converges below this largest free force, x mu h: the explicit solver's steady
    # test (1e-8 moves the fold by 5e-6 s).
    newton_tol: float = 1e-6
    # Newton iterations allowed for a stage's first equilibrium (from the laid shape, far off).
    settle_iterations: int = 200
