"""Calibration: robot-tracker frame identification, humerus digitizing, tool frames."""
