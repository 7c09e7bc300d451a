"""The tasks: what a controller is asked to do and how it is scored.

- `commands`: the velocity commands of eqs. (27) and (28); `paths`: the paths of eqs. (29), (30), the right
  turn and path files;
- `episodes`: the closed loops (a velocity episode, an autonomous drive) on any plant and controller;
- `metrics`: every metric (RMS and settled errors, cross-track, overshoot, constraints);
  `rows`: one episode → the row a comparison table, a sweep or `wmr_sim.evaluate` writes;
- `nominal_plant`: eq. (7) as a plant (``--plant nominal``); `batched`: N robots and controllers in one process.

Imports the plant, the controllers and `wmr_sim.io`; never a study, the settings or the CLI.
"""
