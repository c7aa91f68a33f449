# The robot cell of rod_insertion.yaml at an industrial clearance (issue 21): 0.25 mm radial
# (0.5 mm diametral, as the pegs and holes of NVIDIA's IndustReal kit), a bore of 96 wall
# pieces (its corners 2.8 um beyond its flats, against 0.10 mm for the default 16) and a 0.5 mm
# chamfer at the mouth (--set task.chamfer=0 for none). The insertion is today's vision-only push
# (no force sensing yet): docs/ROBOT_CELL.md reports what it does at this clearance.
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
  goal_offset_px: 80.0               # alignment goal above the pipe's upper end [px]
  alignment:                         # stage switch: |ix| < px [px] and |i_alpha| < slope (iy unchecked) ...
    px: 1.5
    slope: 0.01
    steps: 6                         # ... on 6 consecutive images ...
    span: 1.6                        # ... whose camera angles span 1.6 rad (> 90 deg: the final check;
                                     # the camera sweeps on while the run lasts, docs/ROBOT_CELL.md)
  insertion_depth: 0.02              # stop 20 mm deep [m]
  push_along_rod: true               # insertion: the vertical move is made along the rod's own axis
  jam_force_n: 2.0                   # stuck short of the depth while pressed harder than this: jammed
  plant:                             # Drake's MultibodyPlantConfig: SAP (lagged) with point contact
    time_step: 0.02                  # 20 steps per look; measured against 2 ms (docs/ROBOT_CELL.md)
    contact_model: point             # or hydroelastic_with_fallback (same outcomes, 2x slower in contact)
    discrete_contact_approximation: lagged
  visualization:                     # Drake's VisualizationConfig (Meshcat: --meshcat, --record)
    publish_proximity: false
    publish_contacts: true             # contact forces (ContactVisualizer)
    publish_inertia: false
camera:
  theta0: 0.0
  step: 0.2                          # [rad] per look-and-move step
  r: 0.35                            # camera radius [m]
  f: 500.0                           # focal length [px]
  axis_offset: [0.0, 0.0]
  period: 0.4                        # camera rate: one image per look-and-move step [s]
controller:
  lam: 0.3
  rank_tolerance: 1.0e-9
calibration:                         # only rough calibration, as in the paper
  r_error: 0.05
  f_error: -0.05
  base_to_table_error: 0.02          # [m] lateral error of the measured base position
policy:
  name: time_sharing
  first_direction: 1.0
  switch_period: 10
  first_subtask: endpoint
stop:
  angle_tolerance_deg: 1.0           # converged: inserted and the rod-pipe angle below this
  max_steps: 200
