from setuptools import find_packages, setup

PACKAGE = "dpa_analysis"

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
    description="Offline analysis of recorded DPA runs: bag reading, metrics, report, plots (no ROS graph).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [],
    },
)
