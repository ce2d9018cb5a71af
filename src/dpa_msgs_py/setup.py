from setuptools import find_packages, setup

PACKAGE = "dpa_msgs_py"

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
    description="DPA-ROS interface contract (standard messages only) and codecs.",
    license="Apache-2.0",
)
