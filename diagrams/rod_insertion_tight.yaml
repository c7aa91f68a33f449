# The robot cell at an industrial clearance (issue 21): 0.25 mm radial (0.5 mm diametral, as the
# pegs and holes of NVIDIA's IndustReal kit), a bore of 96 wall pieces (its corners 2.8 um
# beyond its flats, against 0.10 mm for the default 16) and a 0.5 mm chamfer at the mouth
# (--set task.chamfer=0 for none). Vision aligns the rod in few looks (the estimator and the
# active camera of rod_insertion_fewest_looks.yaml); the insertion is force-guided: the wrist's
# force-torque sensor, admittance on the commanded pose, a search on the pipe's face guided by
# the sensed moment, and
# a back-off under the 20 N limit (docs/ROBOT_CELL.md, "An industrial clearance").
#   partial-servo simulate diagrams/rod_insertion_tight.yaml --out out/tight
#   partial-servo simulate diagrams/rod_insertion_tight.yaml --set task.insertion_control=vision --out out/push
task: !InsertionCell
  p0: [0.03, 0.08, -0.03, 0.3, -0.25]  # start: rod end relative to the pipe top [m], slope errors
  alpha_d: 0.2                       # the pipe's direction (alpha_d, 1, beta_d): about 13 deg tilt
  beta_d: -0.1
  pipe_length: 0.12
  bore_radius: 0.00525               # rod radius 5 mm: 0.25 mm clearance
  outer_radius: 0.010
  bore_segments: 96                  # wall pieces around the bore
  chamfer: 0.0005                    # 45-degree chamfer at the mouth [m]
  pipe_top_height: 0.30
  base_distance: 0.65                # the arm's base from the table's centre [m]
  width: 640                         # image [px]; the focal length is camera.f
  height: 480
  line_spacing: 20                   # [px]
  goal_offset_px: 40.0               # hover goal above the pipe's upper end [px] (28 mm)
  alignment:                         # stage switch: the estimate confident and within these of the hover, (iy unchecked)
    px: 1.5                          # and |ix| < px [px], |i_alpha| < slope ...
    slope: 0.01
    steps: 3                         # ... on 3 consecutive images ...
    span: 0.6                        # ... whose camera angles span 0.6 rad
  insertion_depth: 0.02              # stop 20 mm deep [m]
  insertion_push: 0.025              # the longest push per look [m], along the rod
  push_along_rod: true               # (the vision push: task.insertion_control=vision)
  insertion_control: force           # the insertion: force-guided and compliant (vision: today's push)
  max_force_n: 20.0                  # the force limit [N]: the arm backs off at 75 % of it
  compliance:                        # the force-guided insertion (cell.compliance)
    period: 0.02                     # [s] the force loop: every plant step
    target_force_n: 5.0              # the axial force it presses with [N]
    search_speed: 0.005              # [m/s] the search's slide towards where the moment puts the bore
    search_radius: 0.003             # [m] beyond it the search gives up
  jam_force_n: 2.0                   # stuck short of the depth while pressed harder than this: jammed
  plant:                             # Drake's MultibodyPlantConfig: SAP (lagged) with point contact
    time_step: 0.02                  # 20 steps per look (the insertion campaign's step)
    contact_model: point             # or hydroelastic_with_fallback (same outcomes, 2x slower in contact)
    discrete_contact_approximation: lagged
  visualization:                     # Drake's VisualizationConfig (Meshcat: --meshcat, --record)
    publish_proximity: false
    publish_contacts: true             # contact forces (ContactVisualizer)
    publish_inertia: false
camera:
  theta0: 0.0
  step: 0.3                          # [rad]: the largest step the active camera makes per look
  r: 0.35                            # camera radius [m]
  f: 500.0                           # focal length [px]
  axis_offset: [0.0, 0.0]
  period: 0.4                        # camera rate: one image per look-and-move step [s]
controller:
  name: estimating                   # the paper's law until the estimate is confident
  lam: 0.3
  lam_estimate: 1.0
  rank_tolerance: 1.0e-9
calibration:                         # only rough calibration, as in the paper
  r_error: 0.05
  f_error: -0.05
  base_to_table_error: 0.02          # [m] lateral error of the measured base position
policy:
  name: active                       # the most informative next view
  first_direction: 1.0
  switch_period: 10
  first_subtask: endpoint
estimator:
  model: perspective
  pixel_noise: 1.0                   # the crossing-point measurement's noise it assumes [px]
  prior_position_std: 0.1
  prior_slope_std: 0.5
  calibration_std: 0.2
  move_noise: 0.02
  move_noise_abs: 1.0e-4
  gate_probability: 0.999
  confident_std: 10.0
  iterations: 5
stop:
  angle_tolerance_deg: 1.0           # converged: inserted and the rod-pipe angle below this
  max_steps: 200
