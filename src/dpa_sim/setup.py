from setuptools import find_packages, setup

PACKAGE = "dpa_sim"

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
        "MuJoCo HalfCheetah sim for DPA: morphologies (vanilla, bigleg), a vectorised batch "
        "core, Gymnasium envs and sim_node."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_node = dpa_sim.sim_node:main",
        ],
    },
)
