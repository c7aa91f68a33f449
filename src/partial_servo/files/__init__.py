"""Output folders and files written whole, with their manifest."""
