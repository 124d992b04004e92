"""ament_python build of the mjtestbed_bridge package (colcon build --packages-select ...)."""

from glob import glob

from setuptools import setup

PACKAGE = "mjtestbed_bridge"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools", "mjtestbed"],
    zip_safe=True,
    maintainer="mjtestbed developers",
    maintainer_email="mjtestbed@example.invalid",
    description="Live ROS 2 bridge to the mjtestbed testbed (lockstep SUT, /cmd_vel in).",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"bridge = {PACKAGE}.node:main"]},
)
