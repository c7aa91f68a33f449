"""What a benchmark's numbers were measured on: the source's git HEAD and a hash of its src/ as
it is on disk (src/ may be edited while a benchmark runs). Imported by the bench scripts (their
folder is on sys.path when they run)."""

import hashlib
import os
import subprocess


def source_fingerprint(root):
    """{"git_head", "src_sha256"} of the checkout at ``root`` (git HEAD, or None outside git)."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        head = None
    digest = hashlib.sha256()
    for folder, _, files in sorted(os.walk(os.path.join(root, "src"))):
        for name in sorted(files):
            if name.endswith((".py", ".yaml")):
                path = os.path.join(folder, name)
                digest.update(os.path.relpath(path, root).encode())
                with open(path, "rb") as stream:
                    digest.update(stream.read())
    return {"git_head": head, "src_sha256": digest.hexdigest()}
