from setuptools import find_packages, setup

PACKAGE = "dpa_learner"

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
    description=(
        "PPO with the DPA anchor penalty for DPA: policy, observation normaliser, rollout "
        "buffer, anchor schedules and a persistent anchor store."
    ),
    license="Apache-2.0",
    entry_points={"console_scripts": ["learner_node = dpa_learner.learner_node:main"]},
)
