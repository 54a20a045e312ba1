"""The paper's runs A and B: the discontinuous law chatters, the continuous one does not."""

from __future__ import annotations

import argparse

from fixedtime_robot.sim.build import build_run


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--meshcat", action="store_true",
                   help="play run B live in a meshcat server on 127.0.0.1 (Ctrl-C to stop)")
    args = p.parse_args()
    results = {}
    for scenario in ("paper-A", "paper-B"):
        run = build_run("su2020_2dof", scenario)
        res = results[scenario] = run.simulate()
        m = res.metrics
        print(f"{scenario}: ||e|| <= 1e-2 from {m.settling[1e-2]:.3f} s, ||e(5 s)|| = "
              f"{m.final_error:.2e} rad, chattering {m.chattering:.4g} N m/s, "
              f"saturated {m.saturated_fraction:.1%}")
    ratio = results["paper-A"].metrics.chattering / results["paper-B"].metrics.chattering
    print(f"the boundary layer (60) lowers the chattering index {ratio:.0f}x")
    if args.meshcat:
        from fixedtime_robot.viz.playback import serve

        try:
            serve(results["paper-B"], ready=lambda url: print(f"open {url} (Ctrl-C to stop)"))
        except KeyboardInterrupt:  # the way to stop it; the server is already closed
            print("stopped")


if __name__ == "__main__":
    main()
