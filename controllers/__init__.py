"""controllers: the networks and learning rules of the paper. Never imports MuJoCo. (Imported as
`wmr_sim.controllers`: wmr_sim/__init__.py has run first, so numpy's BLAS is single-threaded and numba's cache
of our compiled functions is `controllers.jit`'s.)"""

from typing import Literal, get_args

PostureName = Literal["pnc", "fuzzy", "pure_pursuit", "kanayama", "posture_mpc"]
POSTURES: tuple[str, ...] = get_args(PostureName)
"""The posture controllers: the PNC (learned, `controllers.pnc`) and the baselines fuzzy (`controllers.fuzzy`),
pure pursuit and Kanayama (`controllers.baselines`), and the kinematic posture MPC (`controllers.posture_mpc`)."""
