"""bruce_drake: control and simulation of the BRUCE miniature biped on Drake."""

__version__ = "0.1.0"
