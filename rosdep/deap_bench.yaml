# rosdep rules for the keys of deap-bench's package.xml files that rosdistro does not define
# (ros/rosdistro 8468e88, 2026-08-22). The -pip keys are what Debian and Ubuntu lack or ship
# too old; the apt path installs them into a venv instead (docs/bench-by-hand.md). To use:
#   echo "yaml file://$PWD/rosdep/deap_bench.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-deap-bench.list
#   rosdep update
python3-zstandard:
  debian: [python3-zstandard]
  ubuntu: [python3-zstandard]
python3-lz4:
  debian: [python3-lz4]
  ubuntu: [python3-lz4]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
python3-pyarrow-pip:
  debian:
    pip:
      packages: [pyarrow]
  ubuntu:
    pip:
      packages: [pyarrow]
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
