"""Behavior trees, motion generators, the impedance controller and the production skills.

Nothing in this package imports a physics engine: it is written against backends.robot_interface.
"""
