"""burden's numerical core: the burden distribution model of Chen et al. (see docs/model.md, References).

Pure functions over SI floats and numpy arrays (depths and radii in m, angles in rad, speeds in
m/s). Only the standard library, numpy and scipy are imported here, and only when used: the
names below load their module on first access, so ``import burden.model`` costs nothing.
"""

from importlib import import_module

_EXPORTS = {
    "BurdenChain": "scene",
    "ChainResult": "scene",
    "Numerics": "scene",
    "Scene": "scene",
    "FurnaceConfig": "furnace_file",
    "default_furnace": "furnace_file",
    "load_furnace": "furnace_file",
}

__all__ = [*_EXPORTS]  # noqa: PLE0604  (listed once, in _EXPORTS: the names load lazily)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
