"""controllers: the networks and learning rules of the paper. Never imports MuJoCo."""

import os as _os
from typing import Literal, get_args

PostureName = Literal["pnc", "fuzzy", "pure_pursuit", "kanayama", "posture_mpc"]
POSTURES: tuple[str, ...] = get_args(PostureName)
"""The posture controllers: the PNC (learned, `controllers.pnc`) and the baselines fuzzy (`controllers.fuzzy`),
pure pursuit and Kanayama (`controllers.baselines`), and the kinematic posture MPC (`controllers.posture_mpc`)."""

# Small matrices only: no BLAS thread pool (see wmr_sim/__init__.py).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
