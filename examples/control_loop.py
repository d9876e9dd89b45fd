"""The AFTSMC run the way a real robot runs it: a 1 kHz loop, one call per period.

Each period the loop reads (q, q̇), calls DigitalController.step(t, q, q̇) and holds the
returned torque until the next period (zero-order hold). The controller keeps its internal
state (u_sw, rho_hat) and the previous velocity between calls; q̈ is a backward difference
(docs/method.md section 3, sampled mode). Here "the robot" is a Pinocchio simulation of a UR5 with
encoder noise and a 30 % loss of effectiveness on the shoulder; swap `read`/`send` for
your robot's driver.

    python examples/control_loop.py
    python examples/control_loop.py --duration 1
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import pinftc
from pinftc.defaults import default_reference, heuristic_gains
from pinftc.loop import DigitalController

PERIOD = 1e-3  # T_c [s]: 1 kHz
SUBSTEPS = 4  # plant integration steps per control period


class SimulatedRobot:
    """Stands in for the hardware: true dynamics, a fault, encoder noise."""

    def __init__(self, robot: pinftc.RobotModel, q0: np.ndarray, v0: np.ndarray, onset: float):
        self.model = robot.model
        self.data = robot.model.createData()
        self.q = q0.copy()
        self.v = v0.copy()
        self.t = 0.0
        self.fault = pinftc.faults.FaultModel.build(
            robot, [pinftc.faults.LossOfEffectiveness(joints=["shoulder_lift_joint"], onset=onset)]
        )
        self.rng = np.random.default_rng(0)

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        noise = self.rng.normal(0.0, 1e-5, self.v.size)
        return pin.integrate(self.model, self.q, noise), self.v + self.rng.normal(
            0, 1e-4, self.v.size
        )

    def send(self, tau: np.ndarray) -> None:
        """Hold tau for one period (RK4 substeps of the true dynamics)."""
        h = PERIOD / SUBSTEPS
        for _ in range(SUBSTEPS):

            def f(t, q, v):
                return v, pin.aba(self.model, self.data, q, v, self.fault.apply(t, q, v, tau))

            k1 = f(self.t, self.q, self.v)
            q2 = pin.integrate(self.model, self.q, 0.5 * h * k1[0])
            k2 = f(self.t + h / 2, q2, self.v + 0.5 * h * k1[1])
            q3 = pin.integrate(self.model, self.q, 0.5 * h * k2[0])
            k3 = f(self.t + h / 2, q3, self.v + 0.5 * h * k2[1])
            q4 = pin.integrate(self.model, self.q, h * k3[0])
            k4 = f(self.t + h, q4, self.v + h * k3[1])
            dq = (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]) / 6
            self.v = self.v + h * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]) / 6
            self.q = pin.integrate(self.model, self.q, h * dq)
            self.t += h


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="run time [s]")
    parser.add_argument("--plot", metavar="DIR", help="write the tracking-error figure to DIR")
    args = parser.parse_args()

    arm = pinftc.load_robot("ur5")
    nominal = arm.scaled(0.95)
    reference = default_reference(arm)
    gains = heuristic_gains(nominal, reference)
    controller = DigitalController(
        pinftc.AFTSMC(nominal, gains), reference, PERIOD, torque_limit=arm.effort_limit
    )
    qd0, vd0, _ = reference(0.0)
    onset = args.duration / 2
    robot = SimulatedRobot(arm, arm.configuration(qd0), vd0, onset)

    warmup = controller.warmup()  # compile the law before the first period
    steps = int(round(args.duration / PERIOD))
    worst = np.zeros(2)  # max |e1| before / after the fault
    compute, error = [], []
    tau = np.empty(arm.nv)  # out=tau: step writes the torque here, no allocation per period
    for k in range(steps):
        t = k * PERIOD
        q, v = robot.read()
        start = time.perf_counter()
        controller.step(t, q, v, out=tau)
        compute.append(time.perf_counter() - start)
        robot.send(tau)
        e1 = np.abs(pin.difference(arm.model, arm.configuration(reference(robot.t)[0]), robot.q))
        worst[int(robot.t >= onset)] = max(worst[int(robot.t >= onset)], e1.max())
        error.append(e1.max())

    rho = controller.z[controller.controller.state_layout["rho_hat"]][0]
    print(
        f"UR5, {steps} control periods at {1 / PERIOD:g} Hz, fault on shoulder_lift_joint "
        f"from t = {onset:g} s"
    )
    print(f"max |e1| before the fault {worst[0]:.3e} rad, after {worst[1]:.3e} rad")
    print(
        f"controller state after the run: rho_hat = {rho:.4g}, |u_sw| max = "
        f"{np.abs(controller.z[: arm.nv]).max():.4g} rad/s^2"
    )
    print(
        f"DigitalController.step: median {1e6 * np.median(compute):.1f} us per call, "
        f"first {1e6 * compute[0]:.1f} us (after warmup() took {warmup:.2f} s)"
    )
    # The controller's own timing, named as ros2_control's; here the simulated robot, not a
    # real-time clock, sets the periodicity (so most periods are "overruns").
    stats = controller.statistics()
    run, period = stats.execution_time, stats.periodicity
    print(
        f"statistics(): execution time mean {1e6 * run.mean:.1f} us, p99 {1e6 * run.p99:.1f} "
        f"us, max {1e6 * run.max:.1f} us; periodicity mean {1e3 * period.mean:.3f} ms; "
        f"{stats.overruns} overruns of {run.count} steps"
    )

    if args.plot:
        path = plot(
            np.arange(1, steps + 1) * PERIOD, np.array(error), np.array(compute), onset, args.plot
        )
        print(f"wrote {path.name}")


def plot(t: np.ndarray, error: np.ndarray, compute: np.ndarray, onset: float, folder: str) -> Path:
    """max_i |e1_i| and the time of each controller call, against time (matplotlib, Agg)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from pinftc.plotting import figure_style

    with figure_style():
        fig = Figure(figsize=(10, 5), dpi=110, layout="constrained")
        FigureCanvasAgg(fig)
        top, bottom = fig.subplots(2, 1, sharex=True)
        top.semilogy(t, np.maximum(error, 1e-12), color="#D55E00", label="AFTSMC at 1 kHz")
        top.set_ylabel("max |e1| [rad]")
        top.set_title("UR5 tracking error through a 30 % loss on shoulder_lift_joint", loc="left")
        bottom.semilogy(t, 1e6 * compute, color="#0072B2", linewidth=0.6)  # log: slow calls show
        bottom.set_ylabel("step() time [µs], log scale")
        bottom.set_xlabel("time t [s]")
        for ax in (top, bottom):
            ax.axvline(onset, color="#444444", linestyle=":", label="fault onset")
        top.legend(loc="upper right")
        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        fig.savefig(out / "control-loop.png", dpi=110, metadata={"Software": None})
    return out / "control-loop.png"


if __name__ == "__main__":
    main()
