"""Stability analysis: linearisation with Drake's tools, camera cycles, Theorem 1, Appendix A;
:mod:`.study` puts them together for ``partial-servo analyse`` (computation only, no output)."""
