"""ament_python package: one layout for `colcon build` on a ROS install and `pip install` without one."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "octnet_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    description="OCTNet trajectory priors from occupancy maps, with ROS 2 nodes",
    packages=find_packages(include=["octnet_core", "octnet_core.*", "octnet_ros", "octnet_ros.*"]),
    package_data={"octnet_core": ["data/*.json", "data/*.safetensors", "data/*.yaml", "data/*.pgm",
                                  "data/models/*.json", "data/models/*.safetensors"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/splits", glob("config/splits/*.txt")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    python_requires=">=3.10",
    install_requires=["numpy", "scipy", "torch", "safetensors", "tqdm", "matplotlib", "pyyaml", "pillow"],
    # the nodes need ROS 2 Jazzy's rclpy and messages (PyPI wheels; README "Install"); the tests pytest and ruff
    extras_require={"ros": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-nav-msgs", "ros-jazzy-visualization-msgs",
                            "ros-jazzy-geometry-msgs", "ros-jazzy-std-srvs"],
                    "test": ["pytest", "ruff", "ros-jazzy-domain-coordinator"]},
    zip_safe=False,
    entry_points={"console_scripts": [
        "octnet = octnet_core.cli:main",
        "predictor = octnet_ros.predictor:console_main",
        "map_publisher = octnet_ros.map_publisher:console_main",
    ]},
)
