from setuptools import find_packages, setup

PACKAGE = "dpa_evaluator"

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
    description="Continual evaluation: evaluator_node runs every published policy on every task's body.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "evaluator_node = dpa_evaluator.evaluator_node:main",
        ],
    },
)
