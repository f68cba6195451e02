r"""The closed loop's right-hand side as one compiled function (DESIGN §11).

One CasADi expression holds everything :func:`flexcert.sim.simulate` integrates: the plant (1)-(3),
the compensation (6), the torque controller — decoupling (11) with the exact jets ``τ̇_d, τ̈_d`` of
:mod:`flexcert.sim.autodiff`, or singular perturbation (10) — and the impedance law (21). It is
generated as C and compiled once per model (cached like the jet stages), so a right-hand side costs one C call
and a few numpy copies instead of tens of Python and Pinocchio calls.

Inside, in the order the controller works:

- ``τ = K(θ − q)``, ``τ̇ = K(θ̇ − q̇)`` with the plant's K;
- the controller's model: ``q̈ = M⁻¹(τ + τ_ext − C q̇ − g)`` by a Cholesky factor of M (ID by
  recursive Newton-Euler), ``q⃛ = M⁻¹(τ̇ + τ̇_ext − d/dt[M w + C q̇ + g]|_{w = q̈})``, the reference
  velocity ``q̇_r = J⁻¹ẋ_d`` and its derivatives by a QR factor of J, then ``τ_d, τ̇_d, τ̈_d`` (the
  torque stage of :class:`~flexcert.sim.autodiff.TorqueJetFunction`);
- the torque law ``u``, ``τ_m = u + B q̈`` (the model's B), the motors' saturation and friction
  (:class:`~flexcert.sim.plant.MotorActuation`) when the plant has them;
- the plant's own ``q̈`` (its own M, C, g and τ_ext when it is not the controller's model) and
  ``θ̈ = (τ_m − τ)/B``; the port power ``q̇ᵀτ_ext − ẋ_dᵀF_ext``.

Gains, K, B and the actuation's numbers are inputs, so the generated code depends on the two models'
numbers only. The divergence event and the rigid loop of :func:`~flexcert.sim.simulate_ideal` have their
own (small) functions. :func:`closed_loop_support` says when this path does not apply (then the
simulator runs its Python right-hand side, and says so).

Where the trajectory has a CasADi expression (``expression(ca, t)``: the built-in ones) and no force is given as
a function of time in Python, :meth:`ClosedLoopFunction.grid_odes` composes the compiled loop with it for CasADi's
own integrators (:mod:`flexcert.sim.integrator`, CVODES): the whole integration in C.

Sampled-data control compiles the same law alone (:func:`sampled_law_function`: τ_m at a sample from the
measured ``(q, q̇, τ, τ̇)``, and the divergence check there) while :mod:`flexcert.sim.sampled_plant` integrates
the plant between samples; :func:`compiled_law` gives the law at any measurement (the reports' commanded
torques). All take the law from one place, :func:`_torque_law`.
"""

from __future__ import annotations

import numpy as np

from . import autodiff
from .autodiff import _force_kind, _jet_stages, symbolic_model
from .codegen import compiled_functions, compiler
from .control import jet_method
from .controllers import CONTROLLERS, Decoupling, output_is_law
from .scenarios import PassiveWall, own_twin
from .plant import MotorActuation
from .task import wrapped_angles

__all__ = ["closed_loop_support", "ClosedLoopFunction", "closed_loop_function", "rigid_loop_function", "rigid_loop_ode",
           "SampledLawFunction", "sampled_law_function", "compiled_law"]


def closed_loop_support(plant, controller, scenario) -> str | None:
    """None when :func:`closed_loop_function` handles this plant, controller and scenario, else the reason."""
    if not controller.timing.continuous:
        return "a sampled controller (the plant alone is integrated between samples)"
    return _law_support(plant, controller, scenario)


def _law_support(plant, controller, scenario) -> str | None:
    """Whether the controller's law, its model and the plant have expressions (any timing)."""
    if CONTROLLERS.get(getattr(controller, "name", None)) is not type(controller):
        return (f"the controller {type(controller).__name__} is not a registered torque law (its law has no "
                f"expression)")
    if not output_is_law(type(controller)):
        return f"the controller {type(controller).__name__} computes its output otherwise than by its law"
    if jet_method() == "differences":
        return "differences requested (the jets setting; FLEXCERT_JETS at the command line)"
    reason = autodiff.jet_support(controller.model, controller.gains, scenario.force)
    if reason is not None:
        return reason
    if plant.actuation is not None and type(plant.actuation) is not MotorActuation:
        return f"the actuation {type(plant.actuation).__name__} has no expression"
    if plant is not controller.model:
        try:
            symbolic_model(plant)
        except NotImplementedError as exc:
            return f"the plant: {exc}"
    return None


def _wrapped(ca, e, angular):
    """``e`` with the ``angular`` entries wrapped to (−π, π] as :func:`flexcert.sim.task.wrap_angle`
    (``π − ((π − e) mod 2π)``, the modulus by ``floor``)."""
    if not angular:
        return e
    two_pi = 2 * np.pi
    rows = []
    for i in range(e.numel()):
        if i in angular:
            a = np.pi - e[i]
            rows.append(np.pi - (a - two_pi * ca.floor(a / two_pi)))
        else:
            rows.append(e[i])
    return ca.vertcat(*rows)


def _angular(robot) -> tuple:
    return wrapped_angles(robot.task_map)


def _factor(ca, A, kind: str):
    """``b ↦ A⁻¹b`` with the symbolic matrix A factorized once: Cholesky (``A = RᵀR``, for M) or QR (for J)."""
    if kind == "cholesky":
        R = ca.chol(A)
        return lambda b: ca.solve(R, ca.solve(R.T, b))
    Q, R = ca.qr(A)
    return lambda b: ca.solve(R, ca.mtimes(Q.T, b))


def _model_side(ca, sym, stages, q, v, tau, tau_dot, X, F, F_dot, wall, Kd, Dd, angular, force_kind, tracking,
                jets: bool):
    """The controller's model at one state: ``(τ_d, τ̇_d, τ̈_d, q̈, τ_ext, F_ext)`` (the jets only when ``jets``)."""
    n, m = sym.n, sym.m
    zero_n = ca.SX.zeros(n)
    xd = [X[k * m:(k + 1) * m] for k in range(5)]
    x, J, JdotF = stages["task"](q, v, F)
    diff = x - xd[0]
    shift = _wrapped(ca, diff, angular) - diff
    if force_kind == "wall":
        F_ext, tau_ext = stages["force"](q, v, wall)
    elif force_kind == "time":
        F_ext, tau_ext = F, ca.mtimes(J.T, F)
    else:
        F_ext, tau_ext = ca.SX.zeros(m), zero_n
    solve_M = _factor(ca, sym.mass(q), "cholesky")
    qdd = solve_M(tau + tau_ext - sym.inverse_dynamics(q, v, zero_n))
    qddd = zero_n
    if jets:
        if force_kind == "wall":
            ext_rate = stages["force_rate"](q, v, qdd, wall)
        elif force_kind == "time":
            ext_rate = JdotF + ca.mtimes(J.T, F_dot)
        else:
            ext_rate = zero_n
        qddd = solve_M(tau_dot + ext_rate - stages["rate"](q, v, qdd)[0])
    r = a = ad = add = zero_n
    if tracking:
        solve_J = _factor(ca, J, "qr")
        track = stages["track"]
        r = solve_J(xd[1])
        d_r = track(q, v, qdd, qddd, r)                              # J⁽ᵏ⁾ r, k = 1..3
        a = solve_J(xd[2] - d_r[0])
        if jets:
            d_a = track(q, v, qdd, qddd, a)
            ad = solve_J(xd[3] - 2 * d_a[0] - d_r[1])
            d_ad = track(q, v, qdd, qddd, ad)
            add = solve_J(xd[4] - 3 * d_ad[0] - 3 * d_a[1] - d_r[2])
    tau_d, d1, d2 = stages["torque"](q, v, qdd, qddd, X, r, a, ad, add, shift, Kd, Dd)
    return tau_d, d1, d2, qdd, tau_ext, F_ext


def _plant_side(ca, sym, q, v, tau, F, wall, force_kind):
    """The plant's own ``(q̈, τ_ext)`` given the joint torque (its M, C, g and kinematics)."""
    n = sym.n
    zero_n = ca.SX.zeros(n)
    J = sym.task_jacobian(q)
    if force_kind == "wall":
        F_ext = PassiveWall.force_expression(ca, sym.task_map(q), ca.mtimes(J, v), wall)
        tau_ext = ca.mtimes(J.T, F_ext)
    elif force_kind == "time":
        tau_ext = ca.mtimes(J.T, F)
    else:
        tau_ext = zero_n
    qdd = _factor(ca, sym.mass(q), "cholesky")(tau + tau_ext - sym.inverse_dynamics(q, v, zero_n))
    return qdd, tau_ext


#: the inputs of the closed-loop function, in order (``actuation``: limits, viscous, Coulomb, smoothing)
LOOP_INPUTS = ("y", "X", "F", "F_dot", "wall", "Kd", "Dd", "Ks", "Kt", "K_model", "B_model", "K_plant", "B_plant",
               "actuation")


def _torque_law(ca, model_sym, stages, law: str, q, v, tau, tau_dot, X, F, F_dot, wall, Kd, Dd, Ks, Kt, K_model,
                B_model, angular_model, force_kind: str, tracking: bool):
    """The motor torque τ_m of the registered controller ``law`` at a measured ``(q, q̇, τ, τ̇)``: its
    :meth:`~flexcert.sim.controllers.Decoupling.law` ((11), (10), ...) on SX, with the compensation (6); and
    ``(τ_d, τ̇_d, q̈, τ_ext, F_ext)`` of the model on the way (τ̇_d only for a law that reads the jets, else None)."""
    controller = CONTROLLERS[law]
    tau_d, d1, d2, qdd, tau_ext, F_ext = _model_side(ca, model_sym, stages, q, v, tau, tau_dot, X, F, F_dot, wall,
                                                     Kd, Dd, angular_model, force_kind, tracking,
                                                     controller.needs_jets)
    u = controller.law(tau_d, d1, d2, tau, tau_dot, Ks, Kt, lambda x: (B_model / K_model) * x, ca.mtimes)
    return u + B_model * qdd, tau_d, d1 if controller.needs_jets else None, qdd, tau_ext, F_ext      # (6)


def _divergence_event(ca, name: str, model_sym, plant_sym, stages, y, X, F, F_dot, wall, Kd, Dd, K_plant,
                      angular_model, angular_plant, force_kind: str, tracking: bool):
    """``name(y, X, K_d, D_d, K_plant) ↦ (‖e‖, ‖τ − τ_d‖, max|q̇|)`` at the true state ``y = (q, q̇, θ, θ̇)``: the
    plant's task error (angles wrapped) and the torque error against the model's τ_d (21), for the simulator's
    divergence bounds."""
    n = model_sym.n
    q, v, th = y[:n], y[n:2 * n], y[2 * n:3 * n]
    zero_n = ca.SX.zeros(n)
    tau_d = _model_side(ca, model_sym, stages, q, v, zero_n, zero_n, X, F, F_dot, wall, Kd, Dd, angular_model,
                        force_kind, tracking, False)[0]
    return ca.Function(name, [y, X, Kd, Dd, K_plant],
                       [ca.cse(_divergence_norms(ca, model_sym, plant_sym, q, v, K_plant * (th - q), tau_d, X,
                                                 angular_plant))])


def _divergence_norms(ca, model_sym, plant_sym, q, v, tau, tau_d, X, angular_plant):
    """``(‖e‖, ‖τ − τ_d‖, max|q̇|)``: the plant's task error against x_d (angles wrapped), the torque error against
    the model's τ_d and the largest joint speed, the norms the simulator's divergence bounds read."""
    e = _wrapped(ca, (plant_sym or model_sym).task_map(q) - X[:model_sym.m], angular_plant)
    return ca.vertcat(ca.norm_2(e), ca.norm_2(tau - tau_d), ca.mmax(ca.fabs(v)))


def _loop_expressions(model_sym, plant_sym, law: str, force_kind: str, tracking: bool, actuated: bool,
                      angular_model: tuple, angular_plant: tuple):
    """The three CasADi functions: ``loop`` (``ẏ`` of ``(q, q̇, θ, θ̇, energy)``, then the event's norms at the
    state, then, for a law that reads the jets, the model's τ_d and τ̇_d), ``event`` (‖e‖, ‖z‖, max|q̇|) and
    ``rigid`` (the loop with ``z ≡ 0`` on the model, for :func:`~flexcert.sim.simulate_ideal`)."""
    import casadi as ca

    SX = ca.SX
    n, m = model_sym.n, model_sym.m
    stages = _jet_stages(model_sym, force_kind, tracking, model_rate=False)
    y, X = SX.sym("y", 4 * n), SX.sym("X", 5 * m)
    F, F_dot, wall = SX.sym("F", m), SX.sym("F_dot", m), SX.sym("wall", m + 4)
    Kd, Dd, Ks, Kt = SX.sym("Kd", m, m), SX.sym("Dd", m, m), SX.sym("Ks", n, n), SX.sym("Kt", n, n)
    K_model, B_model, K_plant, B_plant = (SX.sym(k, n) for k in ("K_model", "B_model", "K_plant", "B_plant"))
    actuation = SX.sym("actuation", 3 * n + 1)
    q, v, th, thd = y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:]
    tau, tau_dot = K_plant * (th - q), K_plant * (thd - v)
    tau_m, tau_d, tau_d_dot, qdd, tau_ext, F_ext = _torque_law(
        ca, model_sym, stages, law, q, v, tau, tau_dot, X, F, F_dot, wall, Kd, Dd, Ks, Kt, K_model, B_model,
        angular_model, force_kind, tracking)
    if plant_sym is None:
        qdd_plant, tau_ext_plant = qdd, tau_ext
    else:
        qdd_plant, tau_ext_plant = _plant_side(ca, plant_sym, q, v, tau, F, wall, force_kind)
    if actuated:
        limit, viscous, coulomb, eps = (actuation[:n], actuation[n:2 * n], actuation[2 * n:3 * n],
                                        actuation[3 * n])
        excess = ca.fmax(ca.fabs(tau_m) - limit, 0)      # the commanded torque beyond the limit (integrated)
        tau_m = ca.fmin(ca.fmax(tau_m, -limit), limit) - viscous * thd - coulomb * ca.tanh(thd / eps)
    else:
        excess = SX.zeros(n)
    power = ca.dot(v, tau_ext_plant) - ca.dot(X[m:2 * m], F_ext) if force_kind != "none" else SX(0)
    ydot = ca.vertcat(v, qdd_plant, thd, (tau_m - tau) / B_plant, power, excess)
    # the divergence event's norms at the state (the grid integration's guard), and for a law that reads the jets
    # the model's τ_d and τ̇_d (the post-processing's, the numbers the law used)
    norms = _divergence_norms(ca, model_sym, plant_sym, q, v, tau, tau_d, X, angular_plant)
    signals = [] if tau_d_dot is None else [ca.densify(tau_d), ca.densify(tau_d_dot)]
    loop = ca.Function("closed_loop", [y, X, F, F_dot, wall, Kd, Dd, Ks, Kt, K_model, B_model, K_plant, B_plant,
                                       actuation], ca.cse([ca.densify(ydot), norms] + signals))
    event = _divergence_event(ca, "loop_event", model_sym, plant_sym, stages, y, X, F, F_dot, wall, Kd, Dd, K_plant,
                              angular_model, angular_plant, force_kind, tracking)
    # the rigid loop M q̈ + C q̇ + g = τ_d + τ_ext on the model (the desired impedance (20))
    yr = SX.sym("y_rigid", 2 * n)
    qr_, vr = yr[:n], yr[n:]
    zero_n = SX.zeros(n)
    tau_dr, _, _, _, tau_ext_r, _ = _model_side(ca, model_sym, stages, qr_, vr, zero_n, zero_n, X, F, F_dot, wall,
                                                Kd, Dd, angular_model, force_kind, tracking, False)
    qdd_r = _factor(ca, model_sym.mass(qr_), "cholesky")(tau_dr + tau_ext_r - model_sym.inverse_dynamics(qr_, vr,
                                                                                                        zero_n))
    rigid = ca.Function("rigid_loop", [yr, X, F, wall, Kd, Dd], [ca.cse(ca.densify(ca.vertcat(vr, qdd_r)))])
    return {"loop": loop, "event": event, "rigid": rigid}


def _wall_inputs(force, force_kind: str, m: int) -> np.ndarray:
    """The passive wall's numbers as the generated functions take them (normal, offset, k, λ, onset; zeros
    without a wall)."""
    if force_kind != "wall":
        return np.zeros(m + 4)
    return force.expression_parameters()


def _actuation_inputs(plant, n: int) -> np.ndarray:
    """The motors' limit, viscous and Coulomb friction and smoothing as the generated functions take them (no
    limit and no friction without an actuation)."""
    if plant.actuation is None:
        return np.concatenate([np.full(n, np.inf), np.zeros(2 * n), [1.0]])
    a = plant.actuation
    limit = np.inf if a.torque_limit is None else a.torque_limit
    return np.concatenate([np.broadcast_to(np.asarray(x, dtype=float), (n,)) for x in
                           (limit, a.viscous_friction, a.coulomb_friction)] + [[a.coulomb_smoothing]])


class ClosedLoopFunction:
    """The compiled closed loop of one plant, controller model, torque law and force kind (module docstring).

    Call :meth:`bind` with the controller and the scenario to get ``rhs(t, y)``, ``event(t, y)`` and
    ``rigid(t, y)`` for ``solve_ivp``. ``backend`` is ``casadi-compiled`` (C through ctypes) or ``casadi``
    (CasADi's evaluator, without a compiler).
    """

    def __init__(self, plant, model, law: str, force_kind: str, tracking: bool):
        model_sym = symbolic_model(model)
        plant_sym = None if plant is model else symbolic_model(plant)
        actuated = plant.actuation is not None
        angular_model, angular_plant = _angular(model), _angular(plant)
        self.n, self.m, self.law, self.force_kind, self.tracking = model.n, model.task_dim, law, force_kind, tracking
        definition = (f"closed-loop|{model_sym.key}|{plant_sym.key if plant_sym else 'same'}|{law}|{force_kind}|"
                      f"{tracking}|{actuated}|{angular_model}|{angular_plant}")
        self._calls, self.sizes, self.backend = compiled_functions(
            definition, lambda: _loop_expressions(model_sym, plant_sym, law, force_kind, tracking, actuated,
                                                  angular_model, angular_plant))

    def _inputs(self, plant, controller, scenario) -> tuple[dict, dict]:
        """The numbers the loop and the rigid loop take besides the state and the scenario's time inputs: the
        gains, the joint data and the force's (by input position), with F = Ḟ = 0 fixed when no force is of time."""
        model, gains = controller.model, controller.gains
        n, m = self.n, self.m
        wall, act = _wall_inputs(scenario.force, self.force_kind, m), _actuation_inputs(plant, n)
        Kd, Dd = np.asarray(gains.Kd, dtype=float), np.asarray(gains.damping(None), dtype=float)
        loop = {4: wall, 5: Kd, 6: Dd, 7: gains.Ks, 8: gains.Kt, 9: model.K, 10: model.B, 11: plant.K, 12: plant.B,
                13: act}
        rigid = {3: wall, 4: Kd, 5: Dd}
        if self.force_kind != "time":                    # no force of time: F = Ḟ = 0 once and for all
            zero_m = np.zeros(m)
            loop.update({2: zero_m, 3: zero_m})
            rigid[2] = zero_m
        return loop, rigid

    def bind(self, plant, controller, scenario):
        """``(rhs, event, rigid)``: functions of ``(t, y)`` with the gains, the joint data and the scenario's
        force fixed. ``rhs`` gives ``ẏ`` of ``(q, q̇, θ, θ̇, supplied energy, ∫max(0, |τ_m| − limit))``; ``event`` gives
        ``(‖e‖, ‖z‖, max|q̇|)`` at ``(q, q̇, θ, θ̇)``; ``rigid`` gives ``(q̇, q̈)`` of the rigid loop at ``(q, q̇)``."""
        n, m = self.n, self.m
        traj, force = scenario.trajectory, scenario.force
        constants, rigid_constants = self._inputs(plant, controller, scenario)
        Kd, Dd = constants[5], constants[6]
        zero_m = np.zeros(m)
        timed = self.force_kind == "time"
        loop = self._calls["loop"].bound(constants)
        event = self._calls["event"].bound({2: Kd, 3: Dd, 4: plant.K})
        rigid = self._calls["rigid"].bound(rigid_constants)
        has_rate = hasattr(force, "derivative")
        jet = traj.jet
        end = 4 * n

        def forces(t):
            return (np.asarray(force.force(t, None, None), dtype=float),
                    np.asarray(force.derivative(t), dtype=float) if has_rate else zero_m)

        if timed:
            def rhs(t, y):
                return loop(y[:end], jet(t).ravel(), *forces(t))[0]

            def rigid_rhs(t, y):
                return rigid(y, jet(t).ravel(), forces(t)[0])[0]
        else:
            def rhs(t, y):
                return loop(y[:end], jet(t).ravel())[0]

            def rigid_rhs(t, y):
                return rigid(y, jet(t).ravel())[0]

        def event_norms(t, y):
            return event(y[:end], jet(t).ravel())[0]

        return rhs, event_norms, rigid_rhs

    def grid_support(self, scenario) -> str | None:
        """None when :meth:`grid_odes` gives the loop to CasADi's integrators, else the reason."""
        if not all(hasattr(self._calls[k], "casadi_function") for k in ("loop", "rigid")):
            return "the loop is not compiled"
        import casadi as ca

        if not ca.has_integrator("cvodes"):
            return "this CasADi has no CVODES"
        if own_twin(scenario.trajectory, "expression") is None:
            return f"the trajectory {type(scenario.trajectory).__name__} has no expression"
        if self.force_kind == "time":
            return f"the external force {type(scenario.force).__name__} is given in Python"
        return None

    def grid_odes(self, plant, controller, scenario, bounds: tuple | None = None):
        """``(ode, rigid_ode, model_torques)``: the loop's and the rigid loop's ``ẏ`` as CasADi functions of
        ``(t, y)``, the compiled functions with the gains, the joint data and the trajectory's expression
        (``scenario.trajectory.expression``) in them, for :func:`flexcert.sim.integrator.grid_integration`; and
        ``model_torques(times, Y) ↦ (τ_d, τ̇_d)``, the controller model's at the states ``Y`` (rows
        ``(q, q̇, θ, θ̇, …)``) as the compiled loop computes them for its law (one call of CasADi's map over the
        samples), or None when the law does not read the jets (the loop does not give them). Only where
        :meth:`grid_support` says None.

        ``bounds = (limit, z_limit, speed_limit)``, the simulator's divergence bounds on ‖e‖, ‖z‖ and max|q̇|: the
        state gets one more entry, a latch ``s`` (start it at 0), and ``ode`` is ``(ẏ, 0)`` while the state is
        inside them and ``s`` is 0, and ``(0, 1)`` from the first time it is not (or a norm is not finite): a run
        that leaves the bounds stays where it left (instead of spending CVODES' steps on a divergence) and ends
        with ``s > 0`` even if the moving target comes back to it, so the caller knows to locate the crossing
        otherwise. None when CasADi cannot load the compiled libraries."""
        import casadi as ca

        n = self.n
        loop = self._calls["loop"].casadi_function()
        t, X = self._reference(scenario)
        rigid = self.rigid_ode(controller, scenario, (t, X))
        if loop is None or rigid is None:
            return None
        constants, _ = self._inputs(plant, controller, scenario)
        fixed = [ca.DM(np.asarray(constants[i], dtype=float)) for i in sorted(constants)]       # inputs 2, 3, ...
        y, yq = ca.MX.sym("y", 5 * n + 1 + (bounds is not None)), ca.MX.sym("y", 4 * n)
        ydot, norms = loop(y[:4 * n], X, *fixed)[:2]
        if bounds is not None:
            limit, z_limit, speed_limit = (float(b) for b in bounds)
            inside = ca.logic_and(ca.logic_and(norms[0] < limit, norms[1] < z_limit),     # a NaN norm is not <
                                  ca.logic_and(norms[2] < speed_limit, y[-1] == 0))
            ydot = ca.vertcat(ca.if_else(inside, ydot, ca.MX.zeros(ydot.shape)), ca.if_else(inside, 0.0, 1.0))
        ode = ca.Function("closed_loop_ode", [t, y], [ydot])
        out = loop(yq, X, *fixed)
        if len(out) < 4:
            return ode, rigid, None
        torques = ca.Function("model_torques", [t, yq], [out[2], out[3]])

        def model_torques(times, Y):
            batch = torques.map(len(times))
            tau_d, tau_d_dot = batch(ca.DM(np.asarray(times, dtype=float)).T, ca.DM(np.asarray(Y[:, :4 * n]).T))
            return np.asarray(tau_d.full()).T, np.asarray(tau_d_dot.full()).T

        return ode, rigid, model_torques

    def rigid_ode(self, controller, scenario, reference: tuple | None = None):
        """The rigid loop's ``ẏ`` (the model's, whatever the plant) as a CasADi function of ``(t, y)``, as
        :meth:`grid_odes` gives it (``reference``: its ``(t, x_d(t))``, when the caller has built it); None when
        CasADi cannot load its library. Only where :meth:`grid_support` says None."""
        import casadi as ca

        rigid = self._calls["rigid"].casadi_function()
        if rigid is None:
            return None
        _, constants = self._inputs(controller.model, controller, scenario)
        t, X = self._reference(scenario) if reference is None else reference
        y = ca.MX.sym("y", 2 * self.n)
        out = rigid(y, X, *[ca.DM(np.asarray(constants[i], dtype=float)) for i in sorted(constants)])
        return ca.Function("rigid_loop_ode", [t, y], [out])

    @staticmethod
    def _reference(scenario):
        """``(t, x_d(t))``: an MX time and the trajectory's expression at it (a jet by rows, as the loop reads X)."""
        import casadi as ca

        ts = ca.SX.sym("t")
        reference = ca.Function("x_d", [ts], [own_twin(scenario.trajectory, "expression")(ca, ts)])
        t = ca.MX.sym("t")
        return t, reference(t)


_LOOPS: dict = {}


def closed_loop_function(plant, controller, scenario) -> ClosedLoopFunction | None:
    """The (cached) :class:`ClosedLoopFunction` for a plant, a controller and a scenario's force and target,
    or None when :func:`closed_loop_support` refuses."""
    if closed_loop_support(plant, controller, scenario) is not None:
        return None
    return _cached(_LOOPS, ClosedLoopFunction, plant, controller, scenario, plant.actuation is not None)


def _cached(cache: dict, cls, plant, controller, scenario, *extra):
    """``cls(plant, model, law, force kind, tracking)``, built once per process for what its expressions are made
    of (the models' numbers, so a robot built again reuses it; ``extra``: further choices that shape them)."""
    model = controller.model
    kind = _force_kind(scenario.force)
    tracking = not bool(getattr(scenario.trajectory, "constant", False))
    key = (symbolic_model(model).key, "same" if plant is model else symbolic_model(plant).key, _angular(model),
           _angular(plant), controller.name, kind, tracking, compiler() is not None, *extra)
    fn = cache.get(key)
    if fn is None:
        fn = cache[key] = cls(plant, model, controller.name, kind, tracking)
    return fn


def rigid_loop_function(robot, gains, scenario):
    """``rigid(t, y)`` of the loop with ``z ≡ 0`` (the desired impedance (20) on ``robot``), or None when the
    compiled path does not apply."""
    controller = Decoupling(robot, gains)
    fn = closed_loop_function(robot, controller, scenario)
    return None if fn is None else fn.bind(robot, controller, scenario)[2]


def rigid_loop_ode(robot, gains, scenario):
    """The rigid loop's ``ẏ`` as a CasADi function of ``(t, y)`` (:meth:`ClosedLoopFunction.grid_odes`), or None
    where :meth:`ClosedLoopFunction.grid_support` refuses."""
    controller = Decoupling(robot, gains)
    fn = closed_loop_function(robot, controller, scenario)
    if fn is None or fn.grid_support(scenario) is not None:
        return None
    return fn.rigid_ode(controller, scenario)



# -- the law at the samples of a sampled-data loop ---------------------------------------------------------------

def _sampled_law_expressions(model_sym, plant_sym, law: str, force_kind: str, tracking: bool, angular_model: tuple,
                             angular_plant: tuple) -> dict:
    """``law`` (τ_m of the law at a sample, from the measured ``(q, q̇, τ, τ̇)``) and ``event`` (‖e‖ of the plant,
    ‖τ − τ_d‖ against the model's τ_d, max|q̇|, at the true state) as CasADi functions."""
    import casadi as ca

    SX = ca.SX
    n, m = model_sym.n, model_sym.m
    stages = _jet_stages(model_sym, force_kind, tracking, model_rate=False)
    q, v, tau, tau_dot = SX.sym("q", n), SX.sym("v", n), SX.sym("tau", n), SX.sym("tau_dot", n)
    X, F, F_dot, wall = SX.sym("X", 5 * m), SX.sym("F", m), SX.sym("F_dot", m), SX.sym("wall", m + 4)
    Kd, Dd, Ks, Kt = SX.sym("Kd", m, m), SX.sym("Dd", m, m), SX.sym("Ks", n, n), SX.sym("Kt", n, n)
    K_model, B_model, K_plant = SX.sym("K_model", n), SX.sym("B_model", n), SX.sym("K_plant", n)
    tau_m = _torque_law(ca, model_sym, stages, law, q, v, tau, tau_dot, X, F, F_dot, wall, Kd, Dd, Ks, Kt, K_model,
                        B_model, angular_model, force_kind, tracking)[0]
    law_fn = ca.Function("sampled_law", [q, v, tau, tau_dot, X, F, F_dot, wall, Kd, Dd, Ks, Kt, K_model, B_model],
                         [ca.cse(ca.densify(tau_m))])
    event = _divergence_event(ca, "sampled_event", model_sym, plant_sym, stages, SX.sym("y", 4 * n), X, F, F_dot,
                              wall, Kd, Dd, K_plant, angular_model, angular_plant, force_kind, tracking)
    return {"law": law_fn, "event": event}


class SampledLawFunction:
    """The compiled law of a built-in controller at the samples of a sampled-data loop, and the divergence check
    there (the Python reference: the controller's ``output`` and the simulator's bounds)."""

    def __init__(self, plant, model, law: str, force_kind: str, tracking: bool):
        model_sym = symbolic_model(model)
        plant_sym = None if plant is model else symbolic_model(plant)
        angular_model, angular_plant = _angular(model), _angular(plant)
        self.n, self.m, self.law, self.force_kind = model.n, model.task_dim, law, force_kind
        definition = (f"sampled-law|{model_sym.key}|{plant_sym.key if plant_sym else 'same'}|{law}|{force_kind}|"
                      f"{tracking}|{angular_model}|{angular_plant}")
        self._calls, self.sizes, self.backend = compiled_functions(
            definition, lambda: _sampled_law_expressions(model_sym, plant_sym, law, force_kind, tracking,
                                                         angular_model, angular_plant))

    def bind(self, plant, controller, scenario):
        """``(law, event)``: ``law(t, q, q̇, τ, τ̇) ↦ τ_m`` and ``event(t, y) ↦ (‖e‖, ‖z‖, max|q̇|)``."""
        model, gains = controller.model, controller.gains
        m = self.m
        traj, force = scenario.trajectory, scenario.force
        wall = _wall_inputs(force, self.force_kind, m)
        Kd, Dd = np.asarray(gains.Kd, dtype=float), np.asarray(gains.damping(None), dtype=float)
        timed = self.force_kind == "time"
        zero_m = np.zeros(m)
        constants = {7: wall, 8: Kd, 9: Dd, 10: gains.Ks, 11: gains.Kt, 12: model.K, 13: model.B}
        if not timed:
            constants.update({5: zero_m, 6: zero_m})
        law_call = self._calls["law"].bound(constants)
        event_call = self._calls["event"].bound({2: Kd, 3: Dd, 4: plant.K})
        has_rate = hasattr(force, "derivative")
        end = 4 * self.n
        last = [None, None]

        def jet(t):                          # the law and the event read the same sample's x_d jet: once
            if last[0] != t:
                last[0], last[1] = t, traj.jet(t).ravel()
            return last[1]

        if timed:
            def law(t, q, v, tau, tau_dot):
                F = np.asarray(force.force(t, None, None), dtype=float)
                F_dot = np.asarray(force.derivative(t), dtype=float) if has_rate else zero_m
                return law_call(q, v, tau, tau_dot, jet(t), F, F_dot)[0]
        else:
            def law(t, q, v, tau, tau_dot):
                return law_call(q, v, tau, tau_dot, jet(t))[0]

        def event(t, y):
            return event_call(y[:end], jet(t))[0]

        return law, event


_SAMPLED_LAWS: dict = {}


def sampled_law_function(plant, controller, scenario) -> SampledLawFunction | None:
    """The (cached) :class:`SampledLawFunction` for a plant, a sampled controller and a scenario, or None when
    the law, its model or the plant has no expressions (:func:`closed_loop_support`'s reasons but the timing)."""
    if controller.timing.continuous or _law_support(plant, controller, scenario) is not None:
        return None
    return _law_function(plant, controller, scenario)


def compiled_law(controller, scenario):
    """``law(t, q, q̇, τ, τ̇) ↦ τ_m``: the law of a built-in controller at a measurement, compiled (any timing; the
    reports' commanded torques at the output samples), or None without a C compiler or where
    :func:`sampled_law_function` would be."""
    model = controller.model
    if compiler() is None or _law_support(model, controller, scenario) is not None:
        return None           # without a compiler CasADi's evaluator is no faster than the Python law
    return _law_function(model, controller, scenario).bind(model, controller, scenario)[0]


def _law_function(plant, controller, scenario) -> SampledLawFunction:
    return _cached(_SAMPLED_LAWS, SampledLawFunction, plant, controller, scenario)
