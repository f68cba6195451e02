"""Design sweep with the public API only: impedance bandwidth against γ, the SP limit and the step deviation.

For the paper's single joint (Table I torque loop), sweep the impedance bandwidth
ω_q/2π, tune the gains, certify each gain set, simulate the 9° → 10° step with
both torque controllers, and plot the certified torque-error gain γ, the
maximum deviation from the ideal impedance (20) and where the
singular-perturbation controller goes unstable.

    python examples/design_sweep.py [--out sweep.png]
"""

from __future__ import annotations

import argparse
import math
import warnings

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flexcert import sim, tuning, verify  # noqa: E402

ROBOT = sim.SingleJoint(link_inertia=2.5, gravity_moment=49.05, stiffness=12000.0, motor_inertia=0.5)
STEP = sim.Scenario(sim.ConstantTarget([math.radians(10)]), q0=[math.radians(9)], duration=2.0, samples=401)


def gains_at(bandwidth_hz: float) -> sim.GainSet:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tuning.TuningWarning)   # K_t < 0 is expected (Table I)
        return tuning.tune(ROBOT, torque_bandwidth_hz=18.0, torque_damping_ratio=0.2,
                           impedance_bandwidth_hz=bandwidth_hz, impedance_damping_ratio=0.7, nominal_q=[0.1745])


def sweep(bandwidths):
    rows = []
    for f in bandwidths:
        g = gains_at(f)
        cert = verify.certify(ROBOT, g)
        dev = {}
        for controller in sim.CONTROLLERS:
            res = sim.simulate(ROBOT, sim.make_controller(controller, ROBOT, g), STEP)
            dev[controller] = math.inf if res.diverged else res.ideal_deviation
        rows.append({"bandwidth_hz": f, "certified": cert.certified, "gamma": cert.gamma, **dev})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="design_sweep.png")
    ap.add_argument("--points", type=int, default=12)
    args = ap.parse_args()
    bandwidths = np.linspace(1.0, 8.0, args.points)
    rows = sweep(bandwidths)
    limit = tuning.sp_stability_limit(ROBOT, gains_at, [1.0], [0.1745]).limit_hz[0]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    a1.plot(bandwidths, [r["gamma"] for r in rows], "o-")
    a1.set_xlabel(r"impedance bandwidth $\omega_q/2\pi$ [Hz]")
    a1.set_ylabel(r"certified $\gamma$ [rad / N m]")
    a1.set_title("certified torque-error gain (every point certified)" if all(r["certified"] for r in rows)
                 else "certified torque-error gain")
    for controller, mk in (("decoupling", "o-"), ("singular-perturbation", "x-")):
        y = [r[controller] if np.isfinite(r[controller]) else np.nan for r in rows]
        a2.semilogy(bandwidths, y, mk, label=controller)
    a2.axvline(limit, color="r", ls="--", label=f"SP limit {limit:.2f} Hz")
    a2.set_xlabel(r"impedance bandwidth $\omega_q/2\pi$ [Hz]")
    a2.set_ylabel(r"max $|x - x_{ideal}|$ [rad] (step 9° → 10°)")
    a2.legend()
    fig.savefig(args.out, dpi=120)
    for r in rows:
        print(f"{r['bandwidth_hz']:5.2f} Hz  certified={r['certified']}  gamma={r['gamma']:.3e}  "
              f"deviation: decoupling {r['decoupling']:.2e}, SP {r['singular-perturbation']:.2e}")
    print(f"SP limit {limit:.3f} Hz; figure: {args.out}")


if __name__ == "__main__":
    main()
