from setuptools import find_packages, setup

PACKAGE = "dpa_recorder"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="The DPA recorder: recorder_node and its ROS-free split rosbag2 writer (MCAP or sqlite3).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "recorder_node = dpa_recorder.recorder_node:main",
        ],
    },
)
