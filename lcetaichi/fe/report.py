"""What a chunk's one-launch report tells the host: its quantities, named once for the whole
package, and the bits of the status word.  Plain Python, so io/ and tests read it without
Taichi.

One name per quantity: the report's keys are the names of the trajectory.npz arrays
(`sim/recorder.py`), of `summary.json`'s energies and of the CSV columns, which add the unit
(`energy_elastic` -> `energy_elastic_J_per_m`).  A new recorded quantity is one entry here and
the line of `Engine.fill_report` that fills it.

Status bits are set in the kernels with atomic_or where the failure is found: by the
constitutive law (fe/material.py: inversion, Gent lock-up) and by the engine (inverted mean
dilatation, non-finite state).  The runner reads them to retry with a smaller step or to say
why a run stopped; `status_reason` says it in words.
"""

# Energies per unit depth of the strip [J/m]
ENERGY_KEYS = ("energy_elastic", "energy_nematic", "energy_kinetic", "energy_dissipated")
# Column k of Engine.report is REPORT_KEYS[k]
REPORT_KEYS = ENERGY_KEYS + ("max_free_force", "mid_x", "mid_y", "min_spacing", "status")
UNITS = {**{k: "J/m" for k in ENERGY_KEYS}, "max_free_force": "N/m", "mid_x": "m", "mid_y": "m",
         "min_spacing": "m", "status": ""}


def csv_column(key: str) -> str:
    """A quantity's CSV column: its name and unit (`energy_elastic_J_per_m`)."""
    unit = UNITS[key].replace("/", "_per_")
    return f"{key}_{unit}" if unit else key


STATUS_OK = 0
STATUS_INVERTED = 1  # an element's J <= 0 at a quadrature point
STATUS_LOCKUP = 2  # Gent limit reached: I1bar - 3 >= Jm
STATUS_NONFINITE = 4  # a NaN or inf in positions or velocities


def status_reason(status: int) -> str:
    """The first failure a status word records, in words (for a solver's reason)."""
    if status & STATUS_NONFINITE:
        return "the forces are NaN or infinite"
    if status & STATUS_INVERTED:
        return "an element inverts (J <= 0)"
    if status & STATUS_LOCKUP:
        return "the Gent chain limit is reached"
    return f"status {status}"
