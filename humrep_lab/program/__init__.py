"""Motion programs: subsampling, segment timing, controller-facing MotionProgram."""
