"""Run every benchmark: ``python -m bench``."""

from bench import bench_dynamics

if __name__ == "__main__":
    bench_dynamics.main()
