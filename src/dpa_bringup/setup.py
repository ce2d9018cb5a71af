from glob import glob

from setuptools import find_packages, setup

PACKAGE = "dpa_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        # `dpa` on the PATH after sourcing install/setup.bash (colcon adds <prefix>/bin).
        ("bin", ["scripts/dpa"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        # The workspace's parameter files, so `ros2 launch` finds them by package.
        (f"share/{PACKAGE}/config", glob("../../config/*.yaml")),
        (f"share/{PACKAGE}/config/experiments", glob("../../config/experiments/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description=(
        "DPA-ROS bring-up: the dpa command, dpa up, sweeps, the launch file, the detectors' "
        "scoreboard and the benchmarks."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "dpa = dpa_bringup.cli:main",
            "lockstep_driver = dpa_bringup.lockstep_driver:main",
        ],
    },
)
