"""The parameter and experiment files of config/, as installed with dpa_bringup.

Commands find them here whatever the working directory: share/dpa_bringup/config/.
"""

from __future__ import annotations

import os

DEFAULT_EXPERIMENT = "experiments/default.yaml"  # `make run` / `dpa run`
PAPER_EXPERIMENT = "experiments/paper_halfcheetah.yaml"
QUALITY_CONFIG = "learner.yaml"  # `dpa bench quality`'s default


def shipped_config(name: str) -> str:
    """The path of config/NAME as installed (share/dpa_bringup/config/NAME)."""
    from ament_index_python.packages import get_package_share_directory

    return os.path.join(get_package_share_directory("dpa_bringup"), "config", name)
