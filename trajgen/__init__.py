"""trajgen: joint waypoints to Catmull-Rom trajectories, sampled at a fixed rate for servos."""

from trajgen.spline import CatmullRom, HermiteSpline, MonotoneCatmullRom

__all__ = ["CatmullRom", "HermiteSpline", "MonotoneCatmullRom", "__version__"]
__version__ = "0.1.0"
