"""The benchmarks of `dpa bench` (one JSON line each): `sim`, `train`, `quality`; the detectors'
scoreboard (`detect`) is `dpa_bringup.scoreboard`."""
