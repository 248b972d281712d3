"""Headless MuJoCo Franka Panda: model lookup, Cartesian impedance control, target safety.

`impedance`, `interpolation` and `safety` hold the math (arrays in, arrays out, time as an
argument); `sim.PandaSim` is the 1 kHz loop that ties them to MuJoCo; `node` serves it over
Zenoh (`lfd-daemon sim`) and `process` starts that node as a child for `execute`, `demo` and tests.
The whole simulator lives here; `transport/` holds only the wire (keys, codec, sessions, links).
"""
