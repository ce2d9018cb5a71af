from setuptools import find_packages, setup

PACKAGE = "dpa_detector"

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
    description="Task-change detectors (reward, state_gmm, dynamics), the flip detector and detector_node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "detector_node = dpa_detector.detector_node:main",
        ],
    },
)
