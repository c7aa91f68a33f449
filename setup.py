"""The package list, which pyproject.toml cannot express alone: every package that setuptools'
discovery finds under src/ (a new subpackage cannot be forgotten), plus the robot cell's models,
the top-level models/ folder installed as the package partial_servo_models (package-dir in
pyproject.toml). Everything else is in pyproject.toml."""

from setuptools import find_packages, setup

setup(packages=[*find_packages("src"), "partial_servo_models"])
