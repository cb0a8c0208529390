#!/usr/bin/env bash
# Fetch, on a machine with PyPI, the wheels that a GPU machine without network needs beside its own
# PyTorch (Python 3.12, x86-64) to run benchmarks/gpu_check.sh: into .whl/ (git-ignored, about 36 MB).
set -euo pipefail
mkdir -p .whl
for package in gymnasium==1.4.0 farama-notifications cloudpickle mujoco==4.1.0 mujoco-core==4.1.0 glfw pyopengl \
    box2d==2.3.10 pygame==2.6.1 lightgbm==4.7.0 narwhals; do
  python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
    --platform manylinux2014_x86_64 --platform manylinux1_x86_64 -d .whl "$package"
done
du -sh .whl
