# Image-based visual servoing of four points with a free-flying eye-in-hand camera: ViSP's
# tutorial-ibvs-4pts through the same pipeline and the same controller, V = -lam pinv(L) E.
# The interaction matrix: --set task.interaction=current (default), desired or mean.
task: !IbvsPoints
  points:                        # the object's points in its frame O [m]
    - [-0.1, -0.1, 0.0]
    - [0.1, -0.1, 0.0]
    - [0.1, 0.1, 0.0]
    - [-0.1, 0.1, 0.0]
  desired_pose: [0.0, 0.0, 0.75, 0.0, 0.0, 0.0]   # cdMo: (tx, ty, tz [m], tux, tuy, tuz [rad])
  # The initial pose error: cMo = desired_pose + p0 = (0.15, -0.1, 1.0 m; 10, -10, 50 deg).
  p0: [0.15, -0.1, 0.25, 0.17453292519943295, -0.17453292519943295, 0.8726646259971648]
  interaction: current           # current | desired | mean (ViSP's CURRENT, DESIRED, MEAN)
  principal_point: [320.0, 240.0]  # (u0, v0) [px], for the pixel figures
  image_size: [640, 480]           # [px]
camera:
  f: 800.0                       # focal length [px] (the pixel figures only)
  period: 0.04                   # sampling time dt [s] (vpSimulatorCamera)
controller:
  lam: 0.5                       # gain [1/s]: V = -lam pinv(L) E; per step the gain is lam dt
  rank_tolerance: 1.0e-9
stop:
  eps: 1.0e-4                    # converged when |E| < eps (normalised image units)
  max_steps: 2000
