"""The studies: each command's work, built from settings, the registry and the tasks.

- `experiments`: supervised drive (eq. (27), with resume), the velocity test, the drive (the builders from settings
  are `wmr_sim.catalogue.build`'s, re-exported here);
- `reproduce` (`wmr reproduce`, the paper's section 4), `seeds` (``--seeds``), `compare` (`wmr compare`; its outputs
  and ``--merge`` in `compare_report`, its forked workers in `compare_pool`), `designs` (``--designs``), the sweep
  (`wmr sweep`: `sweep_spec` the file's format → `sweep_plan` the cells, keys, trainings and tunings → `sweep` runs
  the plan, `sweep_cell` what a worker runs → `sweep_report`), `bench` (`wmr bench`), `fidelity` (the nominal model
  against MuJoCo), `report` (`wmr report`: results pages from run directories).

Nothing below (tasks, envs, plant, io, controllers, settings, registry, catalogue) imports a study.
"""
