"""Run every benchmark: ``python -m bench``."""

from bench import bench_dynamics, bench_erg, bench_mpc, bench_viz, bench_walking

if __name__ == "__main__":
    print("== dynamics and the stand loop ==")
    bench_dynamics.main([])
    print("== walking stack ==")
    bench_walking.main([])
    print("== reference governor ==")
    bench_erg.main([])
    print("== flight MPC ==")
    bench_mpc.main([])
    print("== replays ==")
    bench_viz.main([])
