# rosdep keys circhyd_ros needs that ros/rosdistro does not define (checked against its
# rosdep/python.yaml and base.yaml, commit 8468e88, 2026-08-22). Named by rosdistro's convention:
# python3-<name> for a distribution package, python3-<name>-pip for a PyPI-only one.
# Add to rosdep once, then `rosdep install --from-paths src --ignore-src -y` resolves them:
#   echo "yaml file://$(pwd)/src/circhyd_ros/rosdep/circhyd_ros.yaml" | \
#     sudo tee /etc/ros/rosdep/sources.list.d/50-circhyd_ros.list && rosdep update
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-zstandard:
  debian: [python3-zstandard]
  ubuntu: [python3-zstandard]
python3-lz4:
  debian: [python3-lz4]
  ubuntu: [python3-lz4]
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
python3-rosbags-pip:
  debian:
    pip:
      packages: [rosbags]
  ubuntu:
    pip:
      packages: [rosbags]
# Debian/Ubuntu packages python3-dask, python3-distributed and python3-optuna exist, but far
# older than the versions requirements.txt pins and the tests ran with: from PyPI.
python3-dask-pip:
  debian:
    pip:
      packages: [dask]
  ubuntu:
    pip:
      packages: [dask]
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
python3-optuna-pip:
  debian:
    pip:
      packages: [optuna]
  ubuntu:
    pip:
      packages: [optuna]
# rosdistro's python3-numba names Debian and Ubuntu bionic/focal only, not noble (Jazzy):
# numba and its llvmlite from PyPI.
python3-numba-pip:
  debian:
    pip:
      packages: [numba]
  ubuntu:
    pip:
      packages: [numba]
