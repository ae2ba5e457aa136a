"""trajgen: joint waypoints to Catmull-Rom trajectories, sampled at a fixed rate for servos.

``from trajgen import Arm, load_plan`` drives an arm from Python (see :class:`trajgen.arm.Arm`).
"""

from trajgen.spline import CatmullRom, HermiteSpline, MonotoneCatmullRom

__all__ = [
    "Arm",
    "CatmullRom",
    "HermiteSpline",
    "MonotoneCatmullRom",
    "Motion",
    "__version__",
    "load_plan",
]
__version__ = "0.1.0"


def __getattr__(name: str):
    # The Arm API and the file loader are imported when first used, so that the command line
    # and the pure mathematics stay quick to import.
    if name in ("Arm", "Motion"):
        from trajgen import arm

        return getattr(arm, name)
    if name == "load_plan":
        from trajgen.config import load_plan

        return load_plan
    raise AttributeError(f"module 'trajgen' has no attribute {name!r}")
