"""humrep_lab: replay recorded human humerus motion on a FANUC M-20iA industrial robot.

The value chain (see ARCHITECTURE.md): motion capture trial -> Trajectory -> Mapping ->
MotionProgram -> Session at the robot -> Verification. SI units (m, rad, s) inside; poses are
``T_a_b`` (pose of frame b expressed in frame a) as (..., 4, 4) arrays.
"""

__version__ = "0.1.0"
"""The package version, stated once: pyproject.toml reads it from here (setuptools ``attr:``),
so ``humrep --version`` needs no ``importlib.metadata`` look-up (≈ 50 ms of every start)."""
