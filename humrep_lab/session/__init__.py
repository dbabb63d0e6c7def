"""Session engine: steps, state, resume, session store, protocols."""
