"""What a run leaves behind: summary.json, trajectory.csv and figures (:mod:`.outputs`), the
figures themselves (:mod:`.plotting`, :mod:`.cell_figures`, :mod:`.analysis_figures`), the
diagram pictures (:mod:`.draw`) and the Meshcat viewer (:mod:`.meshcat`).

The plotting modules never choose a matplotlib backend: the command line sets ``Agg`` before
it imports them, a notebook keeps its inline backend.
"""
