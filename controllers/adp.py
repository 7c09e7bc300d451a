"""The adaptive-critic family's settings as the studies use them: each design's tuned learning rates, the VNC's named
option sets, and the designs with preview and memory (`controllers.vnc` holds the designs themselves, one row each
of `controllers.vnc.DESIGN_TABLE`, and the one step they share). Never imports MuJoCo."""

from __future__ import annotations

import dataclasses

from wmr_sim.controllers.vnc import VNCConfig

_BALANCED = {
    "preview": True,
    "memory": True,
    "precondition": 0.65,
    "alpha": 0.5,
    "beta": 0.02,
    "action_decay": 150000,
}
VARIANTS: dict[str, dict] = {
    "preview": {"preview": True},
    "memory": {"memory": True},
    "effort": {"effort": 1e-5, "effort_state": False},
    "plus": {"preview": True, "memory": True},
    "fast": {"preview": True, "memory": True, "input_scale": (2.5, 1.0, 2.5, 1.0)},
    "smooth": {"preview": True, "effort": 1e-6, "effort_state": True, "utility_weights": (3.0, 1.0)},
    "quick": {"preview": True, "precondition": 0.75, "alpha": 0.3, "beta": 0.03, "action_decay": 150000},
    "balanced": _BALANCED,
    "steady": {**_BALANCED, "input_scale": (1.5, 1.0, 1.5, 1.0), "error_rate_relative": 20.0},
}
"""Named option sets (`wmr compare` rows ``dhp_<name>``, `compare.dhp_variants`), chosen by benchmarks/vnc_options.py
(its measurements: docs/results.md): "plus" (configs/dhp-plus.toml) preview and memory; "fast" the same with v and
v_d seen × 2.5 (the v channel learns far slower than ω through B̄ᵀλ: B̄'s common direction is the weaker); "smooth"
(configs/dhp-smooth.toml) preview, u(n−1) as a state and the v error weighed 3 in U, for smooth torques; "quick"
(configs/dhp-quick.toml) preview, the preconditioned action step and a decaying action rate, to learn eq. (27) in
tens of thousands of steps; "balanced" (configs/dhp-balanced.toml) "quick" with memory at the rates of the floor
targets' screen (benchmarks/vnc_floor.py): as quick to learn, closer to the classic loops once learnt; "steady"
(configs/dhp-steady.toml) "balanced" with v and v_d seen × 1.5 and the learning step's rates cut where the tracking
error is an outlier (`error_rate_relative` 20: the step after a jump of the command no longer kicks the weights),
the rung of that screen closest to every floor target (docs/results/vnc-floor.md)."""

TUNED: dict[str, dict] = {
    "dhp": {"alpha": 0.8, "beta": 0.1},
    "hdp": {"alpha": 0.3, "beta": 0.1, "excitation": 1.0, "critic_features": "quadratic"},
    "gdhp": {"alpha": 0.8, "beta": 0.1},
    "adhdp": {
        "alpha": 0.03,
        "beta": 0.1,
        "excitation": 2.0,
        "critic_features": "quadratic",
        "action_warmup": 20000,
        "critic_sync_every": 25,
    },
    "idhp": {"alpha": 0.3, "beta": 0.01, "excitation": 1.0},
}
"""Each design's learning rates as `benchmarks/design_grid.py` chose them (α × β, 100 eq. (27) cycles on MuJoCo,
seeds 0–2, the lowest mean score among the points where no seed diverged; the scores in docs/results.md), for
`wmr compare --designs` and the designs of a sweep. The same rule for DHP picks β 0.1 over its default 0.01;
`VNCConfig`'s defaults — what `wmr train` uses — stay the paper-tested ones. HDP's critic sees the tracking error's
products (`critic_features` "quadratic"): with the plain inputs a scalar critic cannot be curved like the cost it
estimates, and HDP learned nothing at any rate (the LQ check, `wmr lq-check`); its rates are from a screen on
MuJoCo eq. (27) with the features (docs/results.md). ADHDP's critic sees them too, and u's products (Q is
quadratic in (e, u)); its action's rate ramps up over the first 20 cycles (`action_warmup`) while the critic learns
Q's dependence on u from an excitation of 2 N m: without the ramp, or at 1 N m, the action followed a critic that had
not yet learnt it and drove the robot away on some seeds; its critic's target network syncs every 25 steps, not 5
(with 5, a seed's critic target diverged late in training) (docs/results.md)."""


def tuned_config(base: VNCConfig, design: str) -> VNCConfig:
    """`base` with `design` and that design's tuned rates (`TUNED`)."""
    if design not in TUNED:
        raise ValueError(f"unknown design {design!r}; choose from {list(TUNED)}")
    return dataclasses.replace(base, design=design, **TUNED[design])


PLUS_TUNED: dict[str, dict] = {
    "dhp": {"beta": 0.01},
    "gdhp": {"beta": 0.01, "gdhp_weight": 0.2},
    "idhp": {},
    "hdp": {},
    "adhdp": {},
}
"""Each design's rates with the options preview + memory, over its `TUNED` ones (benchmarks/vnc_options.py, seeds 0–2,
500 cycles on MuJoCo; what each point measured is in docs/results.md): DHP learns with the paper-tested β 0.01
("dhp_plus" is then configs/dhp-plus.toml exactly); GDHP with β 0.01 and the J error weighed 0.2 (at its β 0.1 the J
target passed `max_weight`, and 0.2 settled eq. (28) better than 0.5); HDP, ADHDP and IDHP keep their rates (HDP's
β 0.1 had diverged with the options on its plain critic, so it had 0.01; with the quadratic features 0.1 lost no
seed and tracked and settled better than 0.01: docs/results/vnc-options.md)."""

PLUS_DESIGNS = tuple(f"{d}_plus" for d in TUNED)
"""The designs with the options, as `wmr compare --designs` and sweeps name them."""

VARIANT_DESIGNS = tuple(f"dhp_{v}" for v in VARIANTS if f"dhp_{v}" not in PLUS_DESIGNS)
"""DHP with each other option set of `VARIANTS`, as `wmr compare` rows and `wmr compare --designs` name them:
the `[vnc]` settings with the variant's options over them (its rates, where it names them)."""


def design_overrides(name: str) -> dict:
    """The settings the design `name` learns with over `[vnc]` (beside ``design``): a design of `TUNED`, its tuned
    rates; ``<design>_plus``, those with preview and memory (`VARIANTS["plus"]`) and its
    `PLUS_TUNED` rates."""
    if name in PLUS_DESIGNS:
        design = name.removesuffix("_plus")
        return {**TUNED[design], **VARIANTS["plus"], **PLUS_TUNED[design]}
    if name in VARIANT_DESIGNS:
        return VARIANTS[name.removeprefix("dhp_")]
    if name not in TUNED:
        raise ValueError(f"unknown design {name!r}; choose from {list(DESIGN_NAMES)}")
    return TUNED[name]


DESIGN_NAMES = (*TUNED, *PLUS_DESIGNS, *VARIANT_DESIGNS)
"""Every name `design_config` takes."""


def learner_config(base: VNCConfig, name: str, *, tuned_dhp: bool = False) -> VNCConfig:
    """The `VNCConfig` the training `name` learns with over `base` (the ``[vnc]`` settings): the one definition of
    what each name of `DESIGN_NAMES` means.

    - a design of `TUNED` other than DHP: that design at its tuned rates; ``<design>_plus``: with preview and memory
      (`VARIANTS["plus"]`) at its `PLUS_TUNED` rates (`design_overrides`);
    - ``dhp_<variant>`` (every variant but "plus"): DHP with the variant's options over `base`'s rates;
    - ``dhp`` and ``dhp_plus``: `base` itself, and `base` with the "plus" options (its rates and design kept) — what
      a training controller of that name (`wmr_sim.catalogue.learners.learner_vnc`: `wmr compare`'s rows, a sweep's
      controllers, `wmr_sim.registry`) learns with; with `tuned_dhp` (`design_config`: ``wmr compare --designs``,
      where every design is at its tuned rates) DHP at `TUNED["dhp"]` and ``dhp_plus`` as every ``<design>_plus``.
      With ``[vnc]``'s default α 0.8 and β 0.01 the two ``dhp_plus`` are the same VNC (configs/dhp-plus.toml); they
      differ only where ``[vnc]`` sets other rates (or a design).
    """
    if not tuned_dhp and name == "dhp":
        return base
    if not tuned_dhp and name == "dhp_plus":
        return dataclasses.replace(base, **VARIANTS["plus"])
    design = "dhp" if name in VARIANT_DESIGNS else name.removesuffix("_plus")
    return dataclasses.replace(base, design=design, **design_overrides(name))


def design_config(base: VNCConfig, name: str) -> VNCConfig:
    """`base` as the design `name` (a design of `TUNED`, ``<design>_plus`` or ``dhp_<variant>``) learns in
    ``wmr compare --designs``, every design at its tuned rates: `learner_config` with ``tuned_dhp``."""
    return learner_config(base, name, tuned_dhp=True)
