"""Benchmark: look-and-move steps per second of the kinematic 3-D diagram (Drake Simulator)
beside two plain loops of the same equations in the same process, and of the vectorised numpy
batch (10,000 initial poses), on this machine.

    .venv/bin/python bench/bench_kinematic.py [--out out/bench] [--steps 2000] [--batch 10000]

- ``diagram``: ``Simulator.AdvanceTo`` of :func:`build_kinematic_diagram` (its LeafSystems on
  the float path, :mod:`partial_servo.maths.float_kernels`).
- ``plain loop``: :func:`partial_servo.analysis.numpy_loop.run_batch` on a batch of one start (the
  vectorised twin, no Drake).
- ``kernel loop``: a Python loop calling the float kernels directly (no Drake, no numpy): the
  cost of the arithmetic alone, so diagram minus kernel loop is the framework's share.
- ``replica``: a diagram of the same topology (five Python LeafSystems with the same ports,
  states, periodic updates, caches and port ``Eval``s) whose functions do no arithmetic: the
  framework's floor for this loop in Python.
- ``batch``: ``run_batch`` on ``--batch`` starts, steps/s summed over the batch.

Prints each rate, microseconds per step and the ratios, checks that the diagram and the kernel
loop end at the same pose, and writes everything to OUT/bench_kinematic.json.
"""

import argparse
import os
import time

import numpy as np
from benchkit import best_of, write_result
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem, ValueProducer
from pydrake.systems.primitives import ConstantVectorSource

from partial_servo.analysis.numpy_loop import run_batch
from partial_servo.diagrams.kinematic import build_kinematic_diagram
from partial_servo.maths import float_kernels
from partial_servo.maths.camera_policies import initial_memory, remember
from partial_servo.scenario import load_scenario

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIO = os.path.join(HERE, "..", "diagrams", "rod_3d.yaml")


def diagram_steps_per_second(scenario, steps, repeats):
    """Steps/s of Simulator.AdvanceTo over ``steps`` periods of the kinematic diagram (no
    monitor: the loggers, sampled by the pipeline's monitor, stay idle), and its final pose."""
    best = 0.0
    for _ in range(repeats):
        built = build_kinematic_diagram(scenario)
        simulator = Simulator(built.diagram)
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(steps * scenario.camera.period)
        best = max(best, steps / (time.perf_counter() - start))
        robot = built.systems["robot"]
        pose = robot.GetMyContextFromRoot(simulator.get_context()).get_discrete_state_vector().CopyToVector()
    return best, pose


class _Replica(LeafSystem):
    """One system of the replica: the named vector inputs (each Eval'd once per call), an
    optional state with its periodic update, outputs of zeros (through a cache entry when
    ``cached``; of the state only when ``from_state``)."""

    def __init__(self, inputs, outputs, state_size=0, state_output=None, cached=False, from_state=False, period=1.0):
        super().__init__()
        self._inputs = [self.DeclareVectorInputPort(name, size) for name, size in inputs]
        if state_size:
            index = self.DeclareDiscreteState(np.zeros(state_size))
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
            if state_output:
                self.DeclareStateOutputPort(state_output, index)
        self._cache = None
        if cached:
            self._cache = self.DeclareCacheEntry(
                "cache",
                ValueProducer(allocate=lambda: AbstractValue.Make((None, False)), calc=self._fill),
                {self.all_input_ports_ticket()},
            )
        for name, size in outputs:
            if from_state:
                self.DeclareVectorOutputPort(
                    name, size, self._calc_from_state, prerequisites_of_calc={self.xd_ticket()}
                )
            else:
                self.DeclareVectorOutputPort(name, size, self._calc)

    def _calc_from_state(self, context, output):
        context.get_discrete_state_vector().get_value().tolist()
        output.SetZero()

    def _read(self, context):
        return [port.Eval(context).tolist() for port in self._inputs]

    def _fill(self, context, value):
        value.set_value((self._read(context), True))

    def _calc(self, context, output):
        if self._cache is not None:
            self._cache.Eval(context)
        else:
            self._read(context)
        output.SetZero()

    def _update(self, context, discrete_state):
        x = context.get_discrete_state_vector().get_value().tolist()
        self._read(context)
        discrete_state.get_mutable_vector().set_value(x)


def replica_steps_per_second(steps, repeats):
    """Steps/s of the arithmetic-free replica of the rod diagram's topology."""
    builder = DiagramBuilder()
    robot = builder.AddSystem(_Replica([("move", 5)], [], 5, "pose"))
    camera = builder.AddSystem(_Replica([("camera_step", 1)], [("X_WC", 12)], 1, "theta", from_state=True))
    measurement = builder.AddSystem(
        _Replica([("pose", 5), ("X_WC", 12), ("noise", 4)], [("image_error", 3), ("valid", 1)], cached=True)
    )
    controller = builder.AddSystem(_Replica([("image_error", 3), ("theta", 1), ("valid", 1)], [("move", 5)]))
    policy = builder.AddSystem(
        _Replica([("image_error", 3), ("theta", 1), ("move", 5), ("valid", 1)], [("camera_step", 1)], 12)
    )
    noise = builder.AddSystem(ConstantVectorSource(np.zeros(4)))
    connect = builder.Connect
    connect(robot.GetOutputPort("pose"), measurement.GetInputPort("pose"))
    connect(camera.GetOutputPort("X_WC"), measurement.GetInputPort("X_WC"))
    connect(noise.get_output_port(0), measurement.GetInputPort("noise"))
    for consumer in (controller, policy):
        for name in ("image_error", "valid"):
            connect(measurement.GetOutputPort(name), consumer.GetInputPort(name))
        connect(camera.GetOutputPort("theta"), consumer.GetInputPort("theta"))
    connect(controller.GetOutputPort("move"), robot.GetInputPort("move"))
    connect(controller.GetOutputPort("move"), policy.GetInputPort("move"))
    connect(policy.GetOutputPort("camera_step"), camera.GetInputPort("camera_step"))
    diagram = builder.Build()
    best = 0.0
    for _ in range(repeats):
        simulator = Simulator(diagram)
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(float(steps))
        best = max(best, steps / (time.perf_counter() - start))
    return best


def plain_loop_steps_per_second(scenario, steps, repeats):
    """Steps/s of the numpy twin (:func:`run_batch`) on the scenario's one start."""
    return steps / best_of(repeats, lambda: run_batch(scenario, steps=steps))[0]


def kernel_loop(scenario, steps):
    """The diagram's loop as plain Python on the float kernels (rod task, no pixel noise):
    returns the final pose. The same order as the diagram: image j of pose j, then the move
    and the camera step, then the memory (diagrams/kinematic.py's docstring)."""
    task, camera = scenario.task, scenario.camera
    maths = task.maths
    controller, policy = scenario.controller_parameters(), scenario.policy_parameters()
    geometry = (task.alpha_d, task.beta_d, task.rod_length, task.pipe_length)
    p = maths.pose_size
    q, theta = list(task.initial_pose()), float(camera.theta0)
    memory, noise = initial_memory(policy, maths), [0.0] * maths.noise_size
    for j in range(steps):
        X_WC = float_kernels.camera_pose_vector(theta, camera.r, camera.axis_offset)
        E, valid = float_kernels.rod_image_error(
            q, X_WC, camera.f, camera.measurement, *geometry, (0.0, 0.0, 0.0), noise
        )
        move = (
            float_kernels.weak_move(maths, E, theta, controller.k, controller.lam, controller.rank_tolerance)
            if valid
            else (0.0,) * p
        )
        step, _ = float_kernels.camera_step(
            policy,
            maths,
            j,
            memory.has_previous and valid,
            memory.direction,
            memory.E_prev,
            E,
            memory.theta_prev,
            theta,
            memory.move_since,
        )
        memory = remember(memory, E, theta, move, valid, step)
        q = [a + b for a, b in zip(q, move)]
        theta += step
    return np.array(q)


def kernel_loop_steps_per_second(scenario, steps, repeats):
    """Steps/s of :func:`kernel_loop`, and its final pose."""
    fastest, _, pose = best_of(repeats, lambda: kernel_loop(scenario, steps))
    return steps / fastest, pose


def batch_steps_per_second(scenario, batch, steps, repeats, seed=0):
    """Sum over the batch of steps/s for ``batch`` random initial poses around the scenario's."""
    rng = np.random.default_rng(seed)
    p0 = np.asarray(scenario.task.p0) * rng.uniform(-1.0, 1.0, (batch, scenario.task.maths.pose_size))
    fastest, _, result = best_of(repeats, lambda: run_batch(scenario, p0=p0, steps=steps))
    return batch * steps / fastest, float(np.mean(result.steps >= 0))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench", help="folder for bench_kinematic.json (default out/bench)")
    parser.add_argument(
        "--steps", type=int, default=2000, help="look-and-move steps of the Drake diagram run (default 2000)"
    )
    parser.add_argument("--batch", type=int, default=10000, help="initial poses in the numpy batch (default 10000)")
    parser.add_argument(
        "--batch-steps", type=int, default=100, help="look-and-move steps of the numpy batch (default 100)"
    )
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats of each; the best is kept (default 3)")
    args = parser.parse_args()
    scenario = load_scenario(SCENARIO, [f"stop.max_steps={args.steps}"])
    diagram_rate, diagram_pose = diagram_steps_per_second(scenario, args.steps, args.repeats)
    plain_rate = plain_loop_steps_per_second(scenario, args.steps, args.repeats)
    kernel_rate, kernel_pose = kernel_loop_steps_per_second(scenario, args.steps, args.repeats)
    pose_difference = float(np.max(np.abs(diagram_pose - kernel_pose)))
    replica_rate = replica_steps_per_second(args.steps, args.repeats)
    batch_rate, converged = batch_steps_per_second(scenario, args.batch, args.batch_steps, args.repeats)
    result = {
        "scenario": "diagrams/rod_3d.yaml",
        "diagram_steps_per_second": diagram_rate,
        "diagram_us_per_step": 1e6 / diagram_rate,
        "diagram_steps": args.steps,
        "plain_loop_steps_per_second": plain_rate,
        "plain_loop_us_per_step": 1e6 / plain_rate,
        "kernel_loop_steps_per_second": kernel_rate,
        "kernel_loop_us_per_step": 1e6 / kernel_rate,
        "diagram_over_plain_loop_time": plain_rate / diagram_rate,
        "diagram_minus_kernel_loop_us": 1e6 / diagram_rate - 1e6 / kernel_rate,
        "replica_us_per_step": 1e6 / replica_rate,
        "diagram_kernel_loop_final_pose_difference": pose_difference,
        "batch_size": args.batch,
        "batch_steps": args.batch_steps,
        "batch_steps_per_second": batch_rate,
        "batch_converged_fraction": converged,
        "batch_over_diagram": batch_rate / diagram_rate,
    }
    print(f"kinematic 3-D diagram : {diagram_rate:10.0f} look-and-move steps/s ({1e6 / diagram_rate:6.1f} us/step)")
    print(
        f"plain numpy loop (1)  : {plain_rate:10.0f} steps/s ({1e6 / plain_rate:6.1f} us/step); "
        f"diagram time / plain loop time {plain_rate / diagram_rate:.2f}"
    )
    print(
        f"float kernel loop     : {kernel_rate:10.0f} steps/s ({1e6 / kernel_rate:6.1f} us/step); "
        f"framework share {1e6 / diagram_rate - 1e6 / kernel_rate:.1f} us/step; "
        f"final poses differ by {pose_difference:.1e}"
    )
    print(
        f"arithmetic-free replica: {replica_rate:8.0f} steps/s ({1e6 / replica_rate:6.1f} us/step): "
        f"the framework's floor for this topology"
    )
    print(
        f"numpy batch of {args.batch:5d}: {batch_rate:10.0f} steps/s (summed over the batch; "
        f"{100 * converged:.1f}% converged in {args.batch_steps} steps)"
    )
    print(f"ratio batch / diagram : {batch_rate / diagram_rate:10.1f}")
    write_result(args.out, "bench_kinematic.json", result)


if __name__ == "__main__":
    main()
