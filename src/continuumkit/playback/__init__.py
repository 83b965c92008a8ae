"""Recorded runs: simulated runs written as real recordings, estimators replayed over them.

``record`` writes what a robot would publish (plus the simulator's truth on its own topics) and
a replay configuration; ``replay`` runs an estimator over any recording, the project's or a
real robot's, configured by a small TOML file (`continuumkit.playback.config`).

Layer: the real robots. Imports `io`, the methods, and `sim` (to simulate a recording);
never `experiments`: the pipelines it shares with an experiment live below it
(`learning.ctr_stream`, `sim.growing_loops`).
"""

from continuumkit.playback.config import METHODS, load_config
from continuumkit.playback.record import RECORDABLE, Recording, record
from continuumkit.playback.replay import replay, run_observer

__all__ = ["METHODS", "RECORDABLE", "Recording", "load_config", "record", "replay", "run_observer"]
