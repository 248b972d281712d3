"""Headless MuJoCo Franka Panda: model lookup, Cartesian impedance control, target safety.

`impedance`, `interpolation` and `safety` hold the math (arrays in, arrays out, time as an
argument); `sim.PandaSim` is the 1 kHz loop that ties them to MuJoCo.
"""
