"""`wmr compare`'s comparison (what `wmr reproduce` ends with) on one process and on forked workers, interleaved in
one run, from a trained run directory; the rows must be equal. `python benchmarks/compare_workers.py RUN_DIR [W ...]`
(RUN_DIR: a `wmr reproduce` or `wmr train` run; default workers 1 2 1 2)."""

import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

from wmr_sim.settings import build, load_toml
from wmr_sim.studies import compare
from wmr_sim.studies.experiments import load_inverse_model, load_trained

run = Path(sys.argv[1])
workers = [int(a) for a in sys.argv[2:]] or [1, 2, 1, 2]
s = build(load_toml(run / "config.toml"))
vnc, inv = load_trained(run, s), load_inverse_model(run, s)
m = json.loads((run / "metrics.json").read_text())
tables = {}
for w in workers:
    ss = dataclasses.replace(s, compare=dataclasses.replace(s.compare, workers=w))
    t0 = time.perf_counter()
    out = Path(tempfile.mkdtemp())
    cm, _ = compare.run_comparison(ss, vnc, inv, train_metrics=m, out=out, sac_steps=0, progress=False)
    print(f"workers {w}: {time.perf_counter() - t0:.1f} s", flush=True)
    tables[w] = {k: v for k, v in cm.items() if "wall" not in k and "us_per_step" not in k}
first = next(iter(tables.values()))
print("rows equal:", all(t == first for t in tables.values()))
