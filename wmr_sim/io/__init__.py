"""Files and output: what every layer may use, and which imports nothing of the simulator.

- `runs`: run directories (claimed atomically), atomic writes, the one checkpoint writer and loader;
- `recording`: Rerun recordings (`wmr view`); `camera`: the chase camera (video, Rerun frames, Gymnasium render);
- `figures`: matplotlib helpers; `progress`: progress lines and bars;
- `resources`: the packaged MJCF models and example sweeps; `provenance`: the hash of the code a result ran;
- `pool`: worker processes (fork or spawn) for the studies; `backends`: a sweep's cells on local workers or Ray.

Nothing here imports another package of `wmr_sim` (`tests/test_layers.py`).
"""
