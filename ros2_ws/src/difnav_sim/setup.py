from glob import glob

from setuptools import find_packages, setup

PACKAGE = "difnav_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="DifNav maintainers",
    maintainer_email="difnav@example.org",
    description="VLN-CE simulator for the DifNav stack",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "simulator = difnav_sim.nodes.simulator_node:main",
            "make_dataset = difnav_sim.cli.make_dataset:main",
        ],
    },
)
