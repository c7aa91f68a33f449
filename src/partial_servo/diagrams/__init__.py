"""The diagram factories: the one wiring of the loop and each task's diagram."""
