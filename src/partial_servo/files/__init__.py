"""Output folders and files written whole (a temporary sibling renamed into place) with their
manifest.json (:mod:`.output_folders`); below the systems, so that every layer that writes can
use it."""
