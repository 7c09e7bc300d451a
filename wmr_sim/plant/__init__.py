"""The plant: the "real" robot in MuJoCo and its settings.

- `wmr_sim.plant.config`: `PlantConfig`, the ``[plant]`` settings (friction, payload, slope, disturbances,
  sensing, the motors' limit); no MuJoCo import, so settings and controllers can read it.
- `wmr_sim.plant.mujoco_plant`: the MJCF model of `models/` built from Table 1 (`wmr_sim.params`), reset,
  torques, the step, and the encoder, odometry and ground-truth readers.

It imports only `wmr_sim.params` and `wmr_sim.io` (the packaged models), never a controller. The nominal model as
a stand-in plant (``--plant nominal``) is a task's choice and lives in `wmr_sim.tasks.nominal_plant`.
"""
