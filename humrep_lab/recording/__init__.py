"""Recording: MCAP schemas, crash-safe writer, reader, replay, rerun logging."""
