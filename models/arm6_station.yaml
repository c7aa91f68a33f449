# The shipped robot cell's station: task.station's default (partial_servo.scenario.tasks.station).
# A scenario's own `task: !InsertionCell {station: {...}}` replaces any of these keys; a user's
# cell gives them all (docs/YOUR_OWN_CELL.md, diagrams/rod_insertion_7dof.yaml).
#
# The station adds the world frames `goal` (the pipe's mouth: task.pipe_top_height, z along the
# pipe's axis), `table_axis` (under the goal, shifted by camera.axis_offset) and `arm_base`
# (task.base_distance from the table's centre, towards -x) before these directives.
package_map: {}
directives:
- add_model: {name: arm6, file: package://partial_servo_models/arm6.urdf}
- add_weld: {parent: arm_base, child: arm6::base}
- add_model: {name: rod, file: package://partial_servo_models/rod.urdf}
- add_weld: {parent: arm6::link6, child: rod::rod}     # the wrist's force-torque sensor
- add_frame:                                           # the rod's lower (far) end
    name: rod::tip
    X_PF: {base_frame: rod::rod, translation: [0.13, 0.0, 0.0]}
- add_model: {name: turntable, file: package://partial_servo_models/turntable.urdf}
- add_weld: {parent: table_axis, child: turntable::table_base}
arm:
  model: arm6
  joints: [joint1, joint2, joint3, joint4, joint5, joint6]
  # The joints' position servos [N m / rad, N m s / rad]: the shoulder and elbow (1-3) and the
  # wrist (4-6) each near or above critical damping for its inertia without being overdamped,
  # so that every joint settles within a look (docs/ROBOT_CELL.md).
  gains: [{p: 1000.0, d: 60.0}, {p: 1000.0, d: 60.0}, {p: 1000.0, d: 60.0},
          {p: 200.0, d: 4.0}, {p: 200.0, d: 4.0}, {p: 200.0, d: 4.0}]
  home: [0.0, -0.4, 0.5, 0.0, 1.9, 0.0]                # the rod pointing down over the pipe
tool:
  flange: arm6::link6
  body: rod::rod
  tip: rod::tip
  axis: [1.0, 0.0, 0.0]                                # in the tip frame: near end -> tip
  colour: [0.85, 0.10, 0.10]                           # rod.urdf's rod_red
part:
  generate: true                                       # the pipe of the task's geometry, at `goal`
  mouth: pipe::mouth
  colour: [0.15, 0.45, 0.85]
table:
  joint: turntable::table_joint
  mount: turntable::platter
  gains: {p: 400.0, d: 15.0}                           # zeta 1.04 for the platter's inertia
camera: null                                           # task.width x task.height, camera.f, centred
