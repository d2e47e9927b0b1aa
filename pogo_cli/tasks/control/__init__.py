"""The control task: a policy (or an open-loop command sequence) drives the actuator every control
period, on the design simulator's converged, event-aware physics (issue 17).

* :mod:`pogo_cli.physics.actuator`: the actuator's limit rule (|u| <= A, |xdot_a| <= V, a
  braking envelope that keeps it off the ends of its travel), and :mod:`pogo_cli.physics.rollout`:
  the one rollout (limit rule, rod, landings, step rewards) every path below runs;
* :mod:`pogo_cli.tasks.control.task`: :class:`~pogo_cli.tasks.control.task.ControlTask`, the one way a
  command sequence is simulated;
* :mod:`pogo_cli.tasks.control.env`: :class:`~pogo_cli.tasks.control.env.ControlEnv`, the Gymnasium env.
"""
