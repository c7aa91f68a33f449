# The occluded stereo pair (paper sec. 5's other setting): how the time to converge grows with
# the probability that a camera is occluded at a step, 0.1 to 0.9, over 500 randomised starts.
#   partial-servo campaign diagrams/campaigns/stereo_occlusion.yaml --out out/stereo_campaign
scenario: ../stereo_occluded.yaml
trials: 500
seed: 2026
distributions:
  task.occlusion.probability: !Uniform {low: 0.1, high: 0.9}
  task.occlusion.seed: !Seed {}
  task.p0: !Uniform {low: [-0.08, -0.08, -0.08, -0.4, -0.4], high: [0.08, 0.08, 0.08, 0.4, 0.4]}
variants:
  lam03: {controller.lam: 0.3}
  lam06: {controller.lam: 0.6}
