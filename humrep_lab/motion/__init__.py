"""Motion data: the Trajectory type, readers and writers, activities, smoothing, augmentation.

``Trajectory`` is imported on first use, so that ``humrep_lab.motion.cli`` (the command-line
registration) can be imported without numpy.
"""

from humrep_lab.lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {"Trajectory": "trajectory"})
__all__ = ["Trajectory"]
