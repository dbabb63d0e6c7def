"""humrep_lab: replay recorded human humerus motion on a FANUC M-20iA industrial robot.

The value chain (see ARCHITECTURE.md): motion capture trial -> Trajectory -> Mapping ->
MotionProgram -> Session at the robot -> Verification. SI units (m, rad, s) inside; poses are
``T_a_b`` (pose of frame b expressed in frame a) as (..., 4, 4) arrays.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("humrep-lab")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"
