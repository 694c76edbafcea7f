"""burden's numerical core: the burden distribution model of Chen et al.

Pure functions over SI floats and numpy arrays (depths and radii in m, angles in rad, speeds in
m/s). Only the standard library, numpy and scipy are imported here.
"""

from .furnace_file import FurnaceConfig, default_furnace, load_furnace
from .scene import BurdenChain, ChainResult, Numerics, Scene

__all__ = ["BurdenChain", "ChainResult", "FurnaceConfig", "Numerics", "Scene", "default_furnace", "load_furnace"]
