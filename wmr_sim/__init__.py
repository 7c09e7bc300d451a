"""wmr_sim: the MuJoCo plant, experiments, run directories and the `wmr` command.

Kept light: importing it does not import MuJoCo (controllers import `wmr_sim.params`).
"""

import os as _os

# Every matrix here is small (at most a few hundred columns, in the LM step of eq. (25)); a BLAS
# thread pool only adds overhead, and with other processes on the cores its busy-waiting threads made
# one LM fit ~500x slower (measured: 113 s against 0.2 s). Set before numpy is first imported;
# an explicit setting in the environment wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
