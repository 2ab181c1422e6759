"""MuJoCo plant: gripper, DLO and obstacles, with ground-truth contact states."""
