from setuptools import find_packages, setup

PACKAGE = "difnav_common"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", ["config/fastdds_large_messages.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="DifNav maintainers",
    maintainer_email="difnav@example.org",
    description="The observation contract, Panorama codec, QoS and signal handling shared by the DifNav nodes",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
)
