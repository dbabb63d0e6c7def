"""Mapping a humerus trajectory to robot joint space (placement + tool-frame optimization)."""
