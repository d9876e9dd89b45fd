"""The paper's experiment (docs/method.md section 7): AFTSMC with the paper's and tuned gains.

python examples/paper_two_link.py                 # 10 s, as in the paper
python examples/paper_two_link.py --duration 2    # quicker
"""

from __future__ import annotations

import argparse

import pinftc


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--fault-rate", type=float, default=1.0, help="iota [1/s] (paper: 1, 10)")
    parser.add_argument("--plot", metavar="DIR", help="write the comparison figures (PNG) to DIR")
    args = parser.parse_args()

    # The scenario comes from scenarios/paper-two-link.toml (shipped with pinftc).
    scenario = pinftc.paper_scenario(fault_rate=args.fault_rate, duration=args.duration)
    print(
        f"{scenario.name}: {scenario.robot.nv} joints, T = {scenario.duration:g} s, "
        f"h = {scenario.step:g} s, fault onset {scenario.faults[0].onset:g} s"
    )

    results = {}
    for key, label, gains in (
        ("aftsmc", "paper gains", pinftc.AFTSMCGains.paper()),
        ("aftsmc-tuned", "tuned gains", pinftc.AFTSMCGains.tuned()),
    ):
        result = results[key] = pinftc.simulate(scenario, "aftsmc", gains=gains)
        m = result.metrics()
        print(f"\nAFTSMC, {label}: status {result.status}")
        for key in (
            "convergence_time_e1",
            "steady_state_error_e1",
            "post_fault_steady_state_error_e1",
            "peak_u1",
            "peak_u2",
        ):
            print(f"  {key:34s} {m[key]:.4g}")
        print(f"  final rho_hat                      {result.rho_hat[-1]:.4g}")

    if args.plot:  # tracking, errors and torques of both gain sets (pinftc.plotting)
        from pinftc.plotting import comparison_figures

        for path in comparison_figures(results, args.plot, prefix="paper-two-link"):
            print(f"wrote {path.name}")


if __name__ == "__main__":
    main()
