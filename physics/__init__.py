"""Domain physics without I/O: procedural tools, pads, environment, scene, sensor, effects, labels."""
