"""BRUCE robot model: parameters, the model builder, the transmission."""
