"""Recording of every stream to MCAP in a child process, and replay."""
