"""BRUCE robot model: parameters and their resolution (config), the model builder,
kinematics, the transmission."""
