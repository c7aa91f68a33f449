"""The robot cell of paper sec. 5: the plant and the rendered camera (:mod:`.model`), the rod's
kinematics and IK (:mod:`.arm_kinematics`), the crossing-point measurement and the stage rules
(:mod:`.crossing_points`), the cell's LeafSystems (:mod:`.systems`) and its diagram
(:mod:`.diagram`)."""
