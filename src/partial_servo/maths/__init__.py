"""The mathematics: pure functions of arrays, no Drake systems (the lowest layer).

The paper's: :mod:`.frames` (the task and camera frames, eq. 11), :mod:`.projection` (weak and
full perspective, eqs. 3, 7-8), :mod:`.jacobians` (the weak-perspective Jacobians and the
controller dP = -lam pinv(J) E, eq. 2), :mod:`.estimation` (eq. 5), :mod:`.camera_policies`
(secs. 4.1.3, 4.2.3, and the policy's memory), :mod:`.tasks` (the two tasks as data). Beyond it:
:mod:`.estimating` (the multi-view estimator, with :mod:`.gauss_newton` its iterated update,
:mod:`.noise_belief` the noise it learns, :mod:`.next_view` its confidence and next view),
:mod:`.imperfect_truth` (the simulated truth's errors), :mod:`.ibvs` (point features). :mod:`.float_kernels`
is the same on one float sample (the systems' float path), :mod:`.measurement_derivatives` the
estimator's measurement derivatives in closed form (floats only); :mod:`.scalar` the
float/AutoDiffXd helpers. Every function runs on float and AutoDiffXd arrays unless it says otherwise.
"""
