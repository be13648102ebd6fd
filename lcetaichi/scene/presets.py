"""Named presets: ``--preset NAME`` is a list of ``--set`` overrides applied before the user's own."""

from __future__ import annotations

from lcetaichi.scene.model import SceneError
from lcetaichi.scene.text import fmt, join_or, suggest


# Chosen from the convergence of every reported number (docs/performance.md, "Numbers to
# quote"; benchmarks/convergence.py).  draft / standard / fine are quasi-static (equilibrium
# between snaps, real-time dynamics through a snap, the light at the physical clock: no time
# scaling, full bulk modulus) at the solver's defaults.  The energies converge with the rows
# through the thickness (where the cis gradient is) and hardly with the element length, so
# standard and fine take elements 4 thicknesses long (mesh.aspect = 4, default 2): fine, rows 6,
# gives the energy release within 1.1 % of rows 12 in less time than rows 4 at aspect 2 took.
# (A finer cis_step buys 0.02 % of fold time; the mesh moves it by more.)
# The explicit-* presets are the explicit solver's earlier presets, kept as its reference for
# dynamics and for the tables made with them (docs/runs.md, the shipped sweeps).
_QUASISTATIC = ["dynamics.solver=quasistatic", "dynamics.bulk_scaling=1"]
_FAST = ["light.pass_interval_rad=0.2", "mesh.dt_factor=0.8", "dynamics.bulk_scaling=0.2",
         "light.time_scale=150"]
_EXPLICIT = ["dynamics.solver=explicit"]
PRESETS: dict[str, list[str]] = {
    "draft": ["mesh.rows=2"] + _QUASISTATIC,
    "standard": ["mesh.rows=4", "mesh.aspect=4"] + _QUASISTATIC,
    "fine": ["mesh.rows=6", "mesh.aspect=4"] + _QUASISTATIC,
    "explicit-draft": ["mesh.rows=2"] + _EXPLICIT + _FAST,
    "explicit-standard": ["mesh.rows=3"] + _EXPLICIT + _FAST,
    "explicit-fine": ["mesh.rows=4"] + _EXPLICIT + [
        "light.pass_interval_rad=0.05", "mesh.dt_factor=0.5", "dynamics.bulk_scaling=1",
        "light.time_scale=300"],
}


def apply_preset(name: str) -> list[str]:
    """The overrides of a named preset (apply them before the user's own --set)."""
    if name not in PRESETS:
        hint = suggest(name, PRESETS)
        extra = f" (did you mean {fmt(hint)}?)" if hint else ""
        raise SceneError(f"--preset {fmt(name)} is not a preset{extra}: must be one of "
                         + join_or(fmt(p) for p in PRESETS))
    return list(PRESETS[name])
