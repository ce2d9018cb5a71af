"""The benchmarks of `dpa bench` (one JSON line each): `sim`, `train`, `update`, `kernels`,
`quality`; the detectors' scoreboard (`detect`) is `dpa_bringup.scoreboard`."""
