"""In-process experiment runner: the graph's cycles and the PyBullet stand-in in one loop, no DDS.

:func:`run_inprocess` runs a :class:`~mm_bringup.scenario.Scenario` with one control method and
returns the :class:`~mm_bringup.runlog.RunLog` (write it with ``analysis.write_run``). It calls the
very cycle objects the nodes wrap, node by node, at the graph's rates, in sim time:

==========================  ============================================================  ==========
graph node                  here                                                          rate
==========================  ============================================================  ==========
joy_player                  ``Scenario.joy_stream()`` (profile time 0 = sim time 0)       joy rate_hz
spaceball_teleop            ``TeleopFilter.update`` per Joy message, ``tick`` on a timer;  50 Hz
                            its ``active`` flag as the node computes it
motion_plan                 ``PlanningCycle.tick``: plans begin at the measured robot, an  50 Hz
                            operator stop ends the plan, the backlog is bounded by s*
perceptive_reference        ``EstimationCycle.step`` (also for ``traditional``: in the     100 Hz
                            graph it bounds the plan's backlog for every method)
coordination_controller     ``ControlCycle.step`` once per state message: estimate gate,   state rate
                            the law, the joint-limit and singularity guards
pybullet_sim                ``PyBulletBackend``: 1 kHz physics, 200 Hz actuators, state     100 Hz
                            published at ``state_rate_hz``, events from the schedule
==========================  ============================================================  ==========

Differences from the graph, on purpose: messages have no transport latency (within one instant the
order is state → Joy → teleop → plan → estimate → control → command), every node holds the whole
plan at once (the graph ships it in 10 Hz chunks), and the command watchdogs of the stand-in never
fire because every command is fresh. The nodes measure the base as ``base_measurement`` says
(the simulated graph reads ``/ground_truth/odom``, standing for a localization); the log's
measured EE pose is the FK of the *true* base pose and the measured arm joints (what
``mm analyze`` computes from a bag).

All processes run on the actuator grid (5 ms by default): a process with a period that is not a
multiple of it runs at the first actuator instant at or after its due time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from mm_bringup.runlog import RunLog, join_plans
from mm_bringup.scenario import Scenario, ScenarioError
from mm_coordination.control import CONTROL_METHODS, Measurement
from mm_coordination.cycle import ControlCycle, CycleOutput
from mm_coordination.estimation import EstimationCycle
from mm_coordination.model import WholeBodyModel
from mm_coordination.path import quat_from_matrix
from mm_coordination.perceptive import Estimate, EstimatorConfig, TravelledDistance
from mm_coordination.plan import SL_P_EE_W, SL_QUAT_EE_W, Plan, plan_id
from mm_coordination.planning import PlanningCycle
from mm_coordination.supervisor import FAULTS
from mm_coordination.teleop import TeleopFilter
from mm_sim_bridge.backend import Backend, SimState
from mm_sim_bridge.events import Event

__all__ = ["BASE_MEASUREMENTS", "ESTIMATOR_RATE_HZ", "ProgressCallback", "run_inprocess"]

#: What the nodes measure the base by: wheel odometry (the graph) or the true pose (diagnostic).
BASE_MEASUREMENTS = ("odometry", "ground_truth")
#: perceptive_reference's rate in the graph [Hz].
ESTIMATOR_RATE_HZ = 100.0
#: Estimator definition of s_a per control method (as perceptive_reference maps it).
_ESTIMATOR_METHOD = {"traditional": "compensated", "perceptive": "compensated", "perceptive_paper": "paper"}
_EPS_S = 1e-9  # s, tolerance of "due" comparisons on the actuator grid
_NAN7 = np.full(7, np.nan)
_NO_PLAN = Plan(2)  # before motion_plan's first tick: an empty plan, as a controller without one

#: ``progress(t_sim [s], duration [s])``, called about once per simulated second.
ProgressCallback = Callable[[float, float], None]


class _Periodic:
    """A timer on sim time: due at t0, t0 + period, ... (never catching up more than once)."""

    def __init__(self, period_s: float, t0: float = 0.0) -> None:
        self.period_s = float(period_s)
        self.next_s = float(t0)

    def due(self, t: float) -> bool:
        if t + _EPS_S < self.next_s:
            return False
        self.next_s += self.period_s
        if self.next_s <= t + _EPS_S:  # fell behind (period shorter than the grid): skip ahead
            self.next_s = t + self.period_s
        return True


class _OdometryState:
    """The nodes' view of the base: odometry pose with unwrapped yaw, travelled distance d."""

    def __init__(self, source: str = "odometry") -> None:
        self.source = source
        self.base_pose: np.ndarray | None = None
        self.base_velocity = np.zeros(2)
        self.q_arm: np.ndarray | None = None
        self.t: float | None = None
        self.distance = TravelledDistance()

    def update(self, state: SimState) -> None:
        if self.source == "odometry":
            o = state.odometry
            pose = np.array([float(o.x_m), float(o.y_m), float(o.yaw_rad)])
            velocity = (float(o.v_mps), float(o.omega_radps))
        else:  # ground truth (a diagnostic: what perfect base sensing would give)
            pose = np.array(state.pose_base_in_world, dtype=float)
            velocity = (float(state.linear_velocity_base_in_base[0]), float(state.angular_velocity_base_in_base[2]))
        if self.base_pose is not None:
            previous = float(self.base_pose[2])
            pose[2] = previous + math.remainder(pose[2] - previous, 2.0 * math.pi)
        self.base_pose = pose
        self.base_velocity = np.array(velocity)
        self.q_arm = np.asarray(state.q_arm_rad, dtype=float).copy()
        self.t = float(state.time_s)
        self.distance.update_from_pose(pose)

    def measurement(self) -> Measurement:
        assert self.base_pose is not None and self.q_arm is not None and self.t is not None
        return Measurement(self.t, self.base_pose.copy(), self.base_velocity.copy(), self.distance.d,
                           self.q_arm.copy())


def _apply_event(backend: Backend, event: Event) -> None:
    """Fire one event on a backend that has no schedule of its own (e.g. the mock)."""
    if event.action in ("block_base", "unblock_base"):
        backend.block_base(event.action == "block_base")
    elif event.action in ("block_arm", "unblock_arm"):
        backend.block_arm(event.action == "block_arm")
    elif hasattr(backend, "apply_event"):
        backend.apply_event(event)  # type: ignore[attr-defined]
    else:
        raise ScenarioError(f"event {event.action!r} is not supported by {type(backend).__name__}")


def _true_base_pose(state: SimState, previous_yaw: float | None) -> np.ndarray:
    x, y, yaw = state.pose_base_in_world
    if previous_yaw is not None:
        yaw = previous_yaw + math.remainder(yaw - previous_yaw, 2.0 * math.pi)
    return np.array([x, y, yaw])


def run_inprocess(
    scenario: Scenario,
    method: str,
    *,
    backend: Backend | None = None,
    progress: ProgressCallback | None = None,
    model: WholeBodyModel | None = None,
    base_measurement: str = "ground_truth",
) -> RunLog:
    """Run one scenario with one control method in process, on the PyBullet stand-in.

    Args:
        scenario: The case (see :mod:`mm_bringup.scenario`).
        method: ``traditional``, ``perceptive`` or ``perceptive_paper``.
        backend: A stand-in to use instead of a fresh ``PyBulletBackend(scenario.sim_config())``;
            the caller owns it (it is reset to the scenario's initial state, not closed) and is
            responsible for its configuration. Its event schedule is replaced by the scenario's
            (a backend without a ``schedule`` attribute gets the events fired by the runner).
        progress: Called as ``progress(t_sim, duration_s)`` about once per simulated second.
        model: The controller's kinematic model (the description's when None).
        base_measurement: ``"ground_truth"`` (default, as config/graph_sim.yaml: the nodes measure
            the base through /ground_truth/odom, standing for an external localization) or
            ``"odometry"`` (wheel odometry, which drifts under skid-steer slip and keeps counting
            while the wheels spin against an obstacle).

    Returns:
        The run log on the sim clock (t from 0 to duration_s, state rate), with the plan's EE path
        as the reference, the scenario's blocked intervals and metadata scenario/method.

    Raises:
        ValueError: unknown method.
        ScenarioError: an event the given backend cannot perform.
    """
    if method not in CONTROL_METHODS:
        raise ValueError(f"unknown control method {method!r}; expected one of {CONTROL_METHODS}")
    if base_measurement not in BASE_MEASUREMENTS:
        raise ValueError(f"base_measurement must be one of {BASE_MEASUREMENTS}, got {base_measurement!r}")
    model = model if model is not None else WholeBodyModel()
    owned = backend is None
    schedule = scenario.event_schedule()
    if backend is None:
        from mm_sim_bridge.pybullet_backend import PyBulletBackend

        backend = PyBulletBackend(scenario.sim_config(), schedule=schedule)
        fire_events = False
    elif hasattr(backend, "schedule"):
        backend.schedule = schedule  # type: ignore[attr-defined]
        fire_events = False
    else:
        fire_events = True
    try:
        return _run(scenario, method, backend, model, progress, schedule if fire_events else None,
                    base_measurement)
    finally:
        if owned:
            backend.close()


class _Recorder:
    """The run's series at the state instants, and the plans it drove, joined at the end.

    It keeps each plan's path as a bag does, row by row as the plan grows (:meth:`plan_rows`), so
    the run's cycles forget the rows behind them as the graph's nodes do.
    """

    def __init__(self) -> None:
        self.rec: dict[str, list[Any]] = {k: [] for k in ("t", "ee", "ee_d", "base", "q", "cb", "ca")}
        self.s_values: dict[str, list[float]] = {k: [] for k in ("ss", "sb", "sa", "sr")}
        self.faults: list[float] = []
        self.s_plan: list[float] = []  # plan name of each sample's s values
        self.plans: list[tuple[float, list[np.ndarray]]] = []  # per plan: blocks of (s, t, p, quat)
        self._rows_taken = 0  # of the last plan
        self.reached: dict[float, float] = {}

    def plan_began(self, plan: Plan) -> None:
        self.plans.append((plan_id(plan), []))
        self._rows_taken = plan.first_index

    def plan_rows(self, plan: Plan) -> None:
        """Take the rows the last plan gained since the last call (before any are forgotten)."""
        if not self.plans or plan.end_index <= self._rows_taken:
            return
        rows = plan.to_rows(self._rows_taken)
        self.plans[-1][1].append(np.concatenate([rows[:, :2], rows[:, SL_P_EE_W], rows[:, SL_QUAT_EE_W]], axis=1))
        self._rows_taken = plan.end_index

    def sample(self, t: float, state: SimState, base_true: np.ndarray, model: WholeBodyModel,
               out: CycleOutput | None, estimate: Estimate | None, plan_name: float) -> None:
        rec = self.rec
        q = np.asarray(state.q_arm_rad, dtype=float)
        pose_true = model.ee_pose_in_world(base_true, q)
        rec["t"].append(t)
        rec["ee"].append(np.concatenate([pose_true.translation, quat_from_matrix(pose_true.rotation)]))
        rec["base"].append(base_true)
        rec["q"].append(q.copy())
        command = out.command if out is not None else None
        if command is not None and not command.safe_stop:
            rec["ee_d"].append(np.concatenate([command.p_ee_desired_in_world, command.quat_ee_desired_in_world]))
        else:
            rec["ee_d"].append(_NAN7)
        if command is not None:
            rec["cb"].append((float(command.v), float(command.omega)))
            rec["ca"].append(np.asarray(command.qdot_arm, dtype=float).copy())
        else:
            rec["cb"].append((0.0, 0.0))
            rec["ca"].append(np.zeros(7))
        values = self.s_values
        if estimate is not None:
            values["ss"].append(estimate.s_star)
            values["sb"].append(estimate.s_b)
            values["sa"].append(estimate.s_a)
        else:
            for key in ("ss", "sb", "sa"):
                values[key].append(math.nan)
        s_ref = float(command.s_ref) if command is not None and not command.safe_stop else math.nan
        values["sr"].append(s_ref)
        self.faults.append(float(FAULTS.index(out.fault) + 1) if out is not None and out.fault else 0.0)
        if math.isfinite(s_ref):  # a plan that another followed is cut where its reference got to
            self.reached[plan_name] = max(self.reached.get(plan_name, -math.inf), s_ref)
        self.s_plan.append(plan_name)

    def log(self, scenario: Scenario, method: str) -> RunLog:
        tables = [(name, np.concatenate(blocks)) for name, blocks in self.plans if blocks]
        table, offsets = join_plans(tables, self.reached)
        if table.shape[0] < 2:
            raise ScenarioError(f"{scenario.where}: the run produced no reference path (no operator motion?)")
        offset_of = dict(offsets)
        shift = np.array([offset_of.get(name, math.nan) for name in self.s_plan])
        s_arrays = {key: np.array(values) + shift for key, values in self.s_values.items()}
        perceptive = method != "traditional"
        rec = self.rec
        nan = np.full(len(rec["t"]), np.nan)
        return RunLog(
            t=np.array(rec["t"]),
            ee_pose_measured=np.array(rec["ee"]),
            base_pose=np.array(rec["base"]),
            q_arm=np.array(rec["q"]),
            ref_s=table[:, 0],
            ref_t=table[:, 1],
            ref_pose=table[:, 2:],
            ee_pose_desired=np.array(rec["ee_d"]),
            cmd_base=np.array(rec["cb"]),
            cmd_arm=np.array(rec["ca"]),
            s_star=s_arrays["ss"] if perceptive else nan,
            s_b=s_arrays["sb"] if perceptive else nan,
            s_a=s_arrays["sa"] if perceptive else nan,
            s_ref=s_arrays["sr"],
            fault=np.array(self.faults),
            blocked_intervals=scenario.blocked_intervals(),
            scenario=scenario.name,
            method=method,
        )


def _run(scenario: Scenario, method: str, backend: Backend, model: WholeBodyModel,
         progress: ProgressCallback | None, events: Any, base_measurement: str) -> RunLog:
    backend.reset(scenario.initial_base_pose, list(scenario.initial_arm_q))
    dt_act = backend.config.actuator_dt_s
    n_steps = int(math.floor(scenario.duration_s / dt_act + 1e-9))

    # the nodes' cycles
    teleop = TeleopFilter(scenario.teleop_config())
    joy = iter(scenario.joy_stream())
    next_joy = next(joy, None)
    planning = PlanningCycle(model, scenario.planning_config(method))
    estimation = EstimationCycle(model, EstimatorConfig(
        method=_ESTIMATOR_METHOD[method],
        characteristic_length_m=float(scenario.plan_value("characteristic_length_m"))))
    control = ControlCycle(model, scenario.control_cycle_config(method))
    teleop_timer = _Periodic(1.0 / scenario.teleop_rate_hz())
    plan_timer = _Periodic(1.0 / float(scenario.plan_value("rate_hz")))
    state_timer = _Periodic(1.0 / float(scenario.sim_value("state_rate_hz")))
    estimator_timer = _Periodic(1.0 / ESTIMATOR_RATE_HZ)

    odom = _OdometryState(base_measurement)
    estimate: Estimate | None = None
    estimate_plan = math.nan
    recorder = _Recorder()
    yaw_true: float | None = None
    next_report = 1.0  # s

    for k in range(n_steps + 1):
        t = k * dt_act
        if events is not None:
            for event in events.due(t):
                _apply_event(backend, event)
        # pybullet_sim publishes the state
        published = state_timer.due(t)
        state: SimState | None = None
        if published:
            state = backend.state()
            odom.update(state)
        measurement = odom.measurement() if odom.base_pose is not None else None
        # joy_player -> spaceball_teleop
        while next_joy is not None and next_joy[0] <= t + _EPS_S:
            teleop.update(next_joy[1], next_joy[2], t)
            next_joy = next(joy, None)
        if teleop_timer.due(t):
            out_teleop = teleop.tick(t)
            planning.on_twist(out_teleop.twist, out_teleop.frame_id, t)
            planning.on_operator(out_teleop.reason == "", t)
        # motion_plan
        if plan_timer.due(t):
            tick = planning.tick(t, measurement.base_pose if measurement else None,
                                 measurement.q_arm if measurement else None)
            if tick.began and planning.plan is not None:
                recorder.plan_began(planning.plan)
        plan = planning.plan
        if plan is not None:
            recorder.plan_rows(plan)
        # perceptive_reference
        if estimator_timer.due(t) and plan is not None and measurement is not None:
            estimate = estimation.step(plan, measurement, t)
            estimate_plan = plan_id(plan)
            planning.set_progress(estimate.s_star, estimate_plan)
        # coordination_controller: one cycle per state message
        out: CycleOutput | None = None
        if published and measurement is not None:
            out = control.step(plan if plan is not None else _NO_PLAN, estimate, estimate_plan, measurement, t)
            if out is not None:
                backend.set_base_velocity(float(out.command.v), float(out.command.omega))
                backend.set_arm_velocities(out.command.qdot_arm)
                if out.fault and plan is not None:  # the controller's state message, as motion_plan takes it
                    planning.on_fault(plan_id(plan))
        if plan is not None:  # what the plan's readers no longer need goes, as in their nodes
            plan.forget_unread(min(estimation.oldest_s(plan), control.oldest_s(plan)))
        # record (at the state instants)
        if published:
            assert state is not None
            base_true = _true_base_pose(state, yaw_true)
            yaw_true = float(base_true[2])
            same = estimate is not None and plan is not None and abs(estimate_plan - plan_id(plan)) <= 1e-9
            recorder.sample(t, state, base_true, model, out, estimate if same else None,
                            plan_id(plan) if plan is not None else math.nan)
        if progress is not None and t + _EPS_S >= next_report:
            progress(t, scenario.duration_s)
            next_report += 1.0
        if k < n_steps:
            backend.step(n_steps=1)

    return recorder.log(scenario, method)
