"""The studies: each command's work, built from settings, the registry and the tasks.

- `experiments`: builders from settings, supervised drive (eq. (27), with resume), the velocity test, the drive;
  `classic`: the classic and model-based loops from settings, tuned on eq. (27); `builtins`: the built-in
  controllers' factories (the registry names them by entry point, as it names yours);
- `reproduce` (`wmr reproduce`, the paper's section 4), `seeds` (``--seeds``), `compare` (`wmr compare`),
  `designs` (``--designs``), `sweep` + `sweep_spec` + `sweep_report` (`wmr sweep`), `bench` (`wmr bench`),
  `fidelity` (the nominal model against MuJoCo), `report` (`wmr report`: results pages from run directories).

Nothing below (tasks, envs, plant, io, controllers, settings, registry) imports a study.
"""
