"""Stability analysis: linearisation with Drake's tools, camera cycles, Theorem 1, Appendix A."""
