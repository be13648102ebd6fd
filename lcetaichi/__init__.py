"""lcetaichi: light-driven snap-through of pre-strained LCE strips.

    import lcetaichi
    run = lcetaichi.run("scenes/aperture-300um-45mW.toml", preset="draft")
    run.midspan()["deflection_um"]
    lcetaichi.load_run("runs/aperture-300um-45mW").summary

`run`, `load_run` and `Run` (docs/api.md) are imported on first use, so ``import lcetaichi``
prints nothing and imports neither Taichi nor matplotlib.
"""

from lcetaichi.version import __version__

__all__ = ["run", "load_run", "Run", "__version__"]

_API = ("run", "load_run", "Run")


def __getattr__(name):
    # plain import statements, so tests/test_house.py sees these edges (lcetaichi -> api, io)
    if name == "run":
        from lcetaichi.api import run as value
    elif name in ("load_run", "Run"):
        from lcetaichi.io import runfolder
        value = getattr(runfolder, name)
    else:  # submodules (lcetaichi.sim, ...) import as usual
        raise AttributeError(f"module 'lcetaichi' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))
