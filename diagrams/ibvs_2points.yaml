# Partial information in the classic setting: the same IBVS loop with two of the four points.
# L is 4 x 6 (rank 4): the features still converge, but the camera's pose along the 2-D null
# space of L (each point sliding along its line of sight) is never observed, so the camera
# stops at another pose with the same image of the two points (docs/IBVS.md).
task: !IbvsPoints
  points:                        # the object's points in its frame O [m]
    - [-0.1, -0.1, 0.0]
    - [0.1, -0.1, 0.0]
  desired_pose: [0.0, 0.0, 0.75, 0.0, 0.0, 0.0]   # cdMo: (tx, ty, tz [m], tux, tuy, tuz [rad])
  # The initial pose error: cMo = desired_pose + p0 = (0.15, -0.1, 1.0 m; 10, -10, 50 deg).
  p0: [0.15, -0.1, 0.25, 0.17453292519943295, -0.17453292519943295, 0.8726646259971648]
  interaction: current           # current | desired | mean
  principal_point: [320.0, 240.0]  # (u0, v0) [px]
  image_size: [640, 480]           # [px]
camera:
  f: 800.0                       # focal length [px] (the pixel figures only)
  period: 0.04                   # sampling time dt [s]
controller:
  lam: 0.5                       # gain [1/s]
  rank_tolerance: 1.0e-9
stop:
  eps: 1.0e-4                    # converged when |E| < eps (normalised image units)
  max_steps: 2000
