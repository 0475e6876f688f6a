from glob import glob

from setuptools import find_packages, setup

PACKAGE = "difnav_policy"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.json") + glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/ablations", glob("config/ablations/*.json")),
        (f"share/{PACKAGE}/checkpoints", glob("checkpoints/*.pt") + glob("checkpoints/*.json")
         + glob("checkpoints/*.md")),
        (f"share/{PACKAGE}/checkpoints/paper", glob("checkpoints/paper/*.pt") + glob("checkpoints/paper/*.md")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="DifNav maintainers",
    maintainer_email="difnav@example.org",
    description="DifNav diffusion navigation policy",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "instruct = difnav_policy.nodes.instruct:main",
            "navigator = difnav_policy.nodes.navigator_node:main",
            "dagger_expert = difnav_policy.nodes.dagger_expert_node:main",
            "baseline = difnav_policy.nodes.baseline_node:main",
            "panorama_assembler = difnav_policy.nodes.panorama_assembler_node:main",
            "waypoint_follower = difnav_policy.nodes.waypoint_follower_node:main",
            "train = difnav_policy.cli.train:main",
            "evaluate = difnav_policy.cli.evaluate:main",
            "dagger = difnav_policy.experiments.dagger_protocol:main",
            "ablations = difnav_policy.experiments.ablations:main",
        ],
    },
)
