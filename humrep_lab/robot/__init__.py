"""FANUC M-20iA model: bundled URDF, vectorized FK/Jacobians, analytic OPW IK, limits."""
