"""Control: clock, 100 Hz loop, trajectories, guarded moves and safety limits."""
