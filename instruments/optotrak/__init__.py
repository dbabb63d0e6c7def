"""NDI Optotrak: OAPI binding, rigid bodies, simulated tracker, serial trigger box."""
