"""Motion data: the Trajectory type, readers and writers, activities, smoothing, augmentation."""

from humrep_lab.motion.trajectory import Trajectory

__all__ = ["Trajectory"]
