"""Hashes of the torques of one episode of each built-in controller (eq. (28) and drives), to check a refactor
leaves them bit for bit: run before and after, diff the JSON. `python benchmarks/builtin_hashes.py [TRAIN_DIR]`."""

import dataclasses
import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from wmr_sim.catalogue.build import classic_loop, model_based_loop
from wmr_sim.io.recording import RerunSink
from wmr_sim.settings import build
from wmr_sim.studies.experiments import load_inverse_model, load_trained, make_plant, run_drive, train
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import run_velocity_episode

try:
    from controllers.baselines import PIGains
except ImportError:
    from wmr_sim.controllers.baselines import PIGains


def h(a):
    return hashlib.sha1(np.ascontiguousarray(a, dtype=float).tobytes()).hexdigest()[:12]


tmp = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
s = build({"train": {"cycles": 4}})
out = {}

trained = {}
try:
    from controllers.adp import VARIANTS, design_config
except ImportError:
    from wmr_sim.controllers.adp import VARIANTS, design_config
for name in ("dhp", "hdp", "idhp", "adhdp_plus", "plus"):
    d = tmp / name
    v = (
        s.vnc
        if name == "dhp"
        else (dataclasses.replace(s.vnc, **VARIANTS[name]) if name == "plus" else design_config(s.vnc, name))
    )
    ss = dataclasses.replace(s, vnc=v)
    if not (d / "metrics.json").exists():
        train(ss, d, progress=False, sink=RerunSink("off"))
    trained[name] = (ss, d)
plant = make_plant(s)
loops = {}
for name, (ss, d) in trained.items():
    loops[name] = lambda ss=ss, d=d: load_trained(
        d, dataclasses.replace(ss, vnc=dataclasses.replace(ss.vnc, learning=True))
    )
loops["dhp_frozen"] = lambda: load_trained(
    trained["dhp"][1], dataclasses.replace(s, vnc=dataclasses.replace(s.vnc, learning=False))
)
loops["pi"] = lambda: classic_loop(s, "pi", PIGains(20.0, 200.0))
loops["computed_torque"] = lambda: classic_loop(s, "computed_torque", PIGains(20.0, 0.0))
loops["lqr"] = lambda: model_based_loop(s, "lqr")
loops["mpc"] = lambda: model_based_loop(s, "mpc")
loops["mpc_preview"] = lambda: model_based_loop(s, "mpc", preview=True)
for name, mk in loops.items():
    ep = run_velocity_episode(plant, mk(), cmd.velocity_test(), feedback="encoder")
    out[f"eq28/{name}"] = h(ep.torque)
inv = load_inverse_model(trained["dhp"][1], s)
for post in ("pnc", "fuzzy", "pure_pursuit", "kanayama", "posture_mpc"):
    ep, _ = run_drive(s, loops["lqr"](), inv, path_name="right_turn", posture=post, arc_gamma=1.1, plant=plant)
    out[f"right_turn_arc/{post}+lqr"] = h(ep.torque) + f" n={len(ep.torque)}"
ep, _ = run_drive(s, loops["dhp"](), inv, path_name="cosine", posture="pnc", plant=plant)
out["cosine/pnc+dhp"] = h(ep.torque) + f" n={len(ep.torque)}"
print(json.dumps(out, indent=1))
