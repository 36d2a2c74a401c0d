"""Closed-loop task environments for policies: the held tool of `simulate` stepped one command at a time in a
measurement world (its pads, sensor, hidden effects and rig errors), with success from the world's true state."""
