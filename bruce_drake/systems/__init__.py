"""LeafSystems of the control stack and of the simulated robot."""
