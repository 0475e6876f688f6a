"""Repair the CMake files exported by the ROS 2 Jazzy PyPI wheels.

The wheels were built on a manylinux image and their exported targets name that machine's
Python include directories (/opt/python/cp3XX-cp3XX/include/python3.XX and numpy's include dir
under it). CMake refuses imported targets whose include paths do not exist, so we point them at
this interpreter's include dir and numpy's. Idempotent: files already repaired are left alone.
"""

import re
import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_PYTHON = re.compile(r"/opt/python/cp3\d+-cp3\d+[^;\"\s)]*")


def replacement(match: re.Match) -> str:
    path = match.group(0)
    if "numpy" in path:
        return numpy.get_include()
    if "/include/python3" in path:
        return sysconfig.get_paths()["include"]
    return sys.prefix


def main() -> int:
    prefix = Path(sys.prefix)
    changed = 0
    for cmake_file in list(prefix.glob("share/**/*.cmake")) + list(prefix.glob("lib/**/*.cmake")):
        text = cmake_file.read_text(errors="surrogateescape")
        if "/opt/python/" not in text:
            continue
        fixed = BUILD_PYTHON.sub(replacement, text)
        if fixed != text:
            cmake_file.write_text(fixed, errors="surrogateescape")
            changed += 1
    print(f"fix_wheel_cmake: repaired {changed} CMake file(s) under {prefix}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
