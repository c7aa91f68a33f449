# The robot cell of rod_insertion.yaml on a different arm: a 7-joint arm with the kinematics,
# joint limits and torque limits of the KUKA LBR iiwa 14 R820 (models/arm7.urdf), holding the
# same rod. The whole cell is in this one file: the station's directives and the frames, joints,
# gains and home configuration the task needs (docs/YOUR_OWN_CELL.md). On this arm the 5-D rod
# task leaves two free directions, the rod's spin and the elbow's self-motion, in which the
# joint-limit avoidance acts (task.joint_limits.avoid; docs/ROBOT_CELL.md).
#   partial-servo simulate diagrams/rod_insertion_7dof.yaml --out out/insertion_7dof
#   partial-servo simulate diagrams/rod_insertion_7dof.yaml --set task.joint_limits.avoid=true --out out/avoid_7dof
task: !InsertionCell
  p0: [0.03, 0.08, -0.03, 0.3, -0.25]  # start: rod end relative to the pipe top [m], slope errors
  alpha_d: 0.2                       # the pipe's direction (alpha_d, 1, beta_d): about 13 deg tilt
  beta_d: -0.1
  pipe_length: 0.12
  bore_radius: 0.007                 # rod radius 5 mm: 2 mm clearance
  outer_radius: 0.010
  pipe_top_height: 0.30
  base_distance: 0.5                 # the station's frame arm_base: 0.5 m from the table's centre
  width: 640                         # image [px]; the focal length is camera.f
  height: 480
  line_spacing: 20                   # [px]
  goal_offset_px: 80.0               # alignment goal above the pipe's upper end [px]
  alignment:                         # stage switch: |ix| < px [px] and |i_alpha| < slope (iy unchecked) ...
    px: 1.5
    slope: 0.01
    steps: 6                         # ... on 6 consecutive images ...
    span: 1.6                        # ... whose camera angles span 1.6 rad
  insertion_depth: 0.02              # stop 20 mm deep [m]
  push_along_rod: true
  jam_force_n: 2.0
  compliance:                        # the force-guided insertion (task.insertion_control: force) for this
    approach_speed: 0.03             # heavier arm: its effective mass along the rod is 4.9 kg (the 6-joint
    slow_speed: 0.005                # arm's: 1.7 kg) and its stiffness there 7,100 N/m (1,900): slower into
    insert_speed: 0.01               # contact [m/s], a softer axial admittance [m/(N s)] (docs/ROBOT_CELL.md)
    axial_admittance: 0.002
  plant:                             # Drake's MultibodyPlantConfig: SAP (lagged) with point contact
    time_step: 0.02
    contact_model: point
    discrete_contact_approximation: lagged
  station:                           # the cell's models (partial_servo.scenario.tasks.station)
    package_map: {}                  # {name: folder} of your own models, relative to this file
    directives:                      # Drake model directives; the station adds the frames goal,
                                     # table_axis and arm_base (placed by the task's keys) first
    - add_model: {name: pedestal, file: package://partial_servo_models/pedestal.urdf}
    - add_weld: {parent: arm_base, child: pedestal::pedestal}
    - add_model: {name: arm7, file: package://partial_servo_models/arm7.urdf}
    - add_weld:                      # the arm on its 0.35 m pedestal
        parent: pedestal::pedestal
        child: arm7::base
        X_PC: {translation: [0.0, 0.0, 0.35]}
    - add_frame:                     # the flange face, x along joint 7's axis (the tool's axis)
        name: arm7::tool_flange
        X_PF: {base_frame: arm7::link7, translation: [0.0, 0.0, 0.045], rotation: !Rpy {deg: [0.0, -90.0, 0.0]}}
    - add_model: {name: rod, file: package://partial_servo_models/rod.urdf}
    - add_weld: {parent: arm7::tool_flange, child: rod::rod}    # the wrist's force-torque sensor
    - add_frame:                     # the rod's lower (far) end
        name: rod::tip
        X_PF: {base_frame: rod::rod, translation: [0.13, 0.0, 0.0]}
    - add_model: {name: turntable, file: package://partial_servo_models/turntable.urdf}
    - add_weld: {parent: table_axis, child: turntable::table_base}
    arm:
      model: arm7
      joints: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]
      gains: [{p: 2000.0, d: 100.0}, {p: 2000.0, d: 100.0}, {p: 1000.0, d: 40.0}, {p: 1000.0, d: 40.0},
              {p: 300.0, d: 6.0}, {p: 300.0, d: 6.0}, {p: 100.0, d: 1.0}]
      home: [0.06, 0.86, 0.0, 1.72, 0.0, 0.56, 0.0]   # elbow up, the rod pointing down over the pipe
      gravity_compensation: driver   # the station's driver holds the arm against gravity at the measured joints
    tool:
      flange: arm7::tool_flange
      body: rod::rod
      tip: rod::tip
      axis: [1.0, 0.0, 0.0]          # in the tip frame: near end -> tip
      colour: [0.85, 0.10, 0.10]     # rod.urdf's rod_red
    part:
      generate: true                 # the pipe of the task's geometry, at the frame goal
      mouth: pipe::mouth
      colour: [0.15, 0.45, 0.85]
    table:
      joint: turntable::table_joint
      mount: turntable::platter
      gains: {p: 400.0, d: 15.0}
    camera: null                     # task.width x task.height, camera.f, centred (or Drake's CameraConfig)
  visualization:
    publish_proximity: false
    publish_contacts: true
    publish_inertia: false
camera:
  theta0: 0.0
  step: 0.2
  r: 0.35
  f: 500.0
  axis_offset: [0.0, 0.0]
  period: 0.4
controller:
  lam: 0.3
  rank_tolerance: 1.0e-9
calibration:
  r_error: 0.05
  f_error: -0.05
  base_to_table_error: 0.02
policy:
  name: time_sharing
  first_direction: 1.0
  switch_period: 10
  first_subtask: endpoint
stop:
  angle_tolerance_deg: 1.0
  max_steps: 200
