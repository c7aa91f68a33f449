"""Output folders and files, written whole, and replaced only when they are provably ours.

Every command that writes a folder (``simulate``, ``sweep``, ``analyse``: :func:`staged_folder`;
``campaign``: :func:`write_manifest` as it goes) leaves a manifest in it, ``manifest.json``::

    {"program": "partial-servo", "command": "simulate", "version": "0.1.0",
     "argv": [...], "written": "2026-12-17T03:50:00+00:00", "files": ["fig9.png", ...]}

``files`` lists, relative to the folder with ``/`` separators, every file the command wrote
there (the manifest itself aside). A folder is replaced whole, or written into, only when

- it is empty or absent, or
- its manifest is readable and lists every file in it (subfolders included), and was written by
  the same command; a folder of another command (a sweep's folder given to ``simulate``) needs
  ``force=True`` (the command line's ``--force``).

Anything else (a user's ``my_plot.png``, an older version's folder without a manifest, the
working folder) is refused with one line (:class:`OutputPathError`, exit status 2) before any
work, and nothing is deleted. :func:`staged_folder` checks again at the moment it replaces.

Whole or nothing: a folder is written into a temporary sibling (``.NAME.tmp-XXXX``) and renamed
into place when complete; on an error or Ctrl-C the sibling is deleted and the earlier folder is
as it was. A single file (the Meshcat replay, a diagram picture) goes through a temporary file in
its folder and ``os.replace`` (:func:`staged_file`).
"""

import contextlib
import datetime
import json
import os
import shutil
import sys
import tempfile

from partial_servo.scenario import ScenarioError

MANIFEST = "manifest.json"
PROGRAM = "partial-servo"


class OutputPathError(ScenarioError):
    """An output path that cannot be written or replaced (a bad input: exit status 2)."""


def _nearest_existing(path):
    """The closest existing ancestor of ``path`` (``path`` itself if it exists)."""
    path = os.path.abspath(path)
    while not os.path.lexists(path):
        parent = os.path.dirname(path)
        if parent == path:
            break
        path = parent
    return path


def _check_creatable_in(path, option, target):
    """The folder that will hold ``target`` exists, or can be created below a writable folder."""
    anchor = _nearest_existing(path)
    if not os.path.isdir(anchor):
        raise OutputPathError(f"{option} {target}: {anchor} is not a folder")
    try:  # a real probe: permissions, read-only mounts, /proc and /sys
        os.rmdir(tempfile.mkdtemp(prefix=".partial-servo-probe-", dir=anchor))
    except OSError as error:
        raise OutputPathError(
            f"{option} {target}: cannot write in the folder {anchor} ({error.strerror or error})"
        ) from None


def folder_files(folder):
    """Every entry below ``folder`` that is not a folder (files, links, sockets), as sorted
    relative paths with ``/``; a symlink to a folder counts as an entry, not followed."""
    found = []
    for root, dirs, files in os.walk(folder):
        for name in list(dirs):
            if os.path.islink(os.path.join(root, name)):
                dirs.remove(name)
                files.append(name)
        relative = os.path.relpath(root, folder)
        for name in files:
            path = name if relative == "." else os.path.join(relative, name)
            found.append(path.replace(os.sep, "/"))
    return sorted(found)


def read_manifest(folder):
    """The manifest of ``folder`` as a dict, or None where there is none or it is not ours
    (unreadable, not JSON, another program's, no file list)."""
    try:
        with open(os.path.join(folder, MANIFEST), encoding="utf-8") as stream:
            manifest = json.load(stream)
    except (OSError, ValueError):
        return None
    if not (
        isinstance(manifest, dict)
        and manifest.get("program") == PROGRAM
        and isinstance(manifest.get("files"), list)
        and isinstance(manifest.get("command"), str)
    ):
        return None
    return manifest


def write_manifest(folder, command, files):
    """Write ``folder``/manifest.json (whole: a temporary file renamed over it) naming
    ``command`` and the ``files`` it wrote there (relative paths)."""
    import partial_servo

    manifest = {
        "program": PROGRAM,
        "command": command,
        "version": partial_servo.__version__,
        "argv": sys.argv,
        "written": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "files": sorted(set(files) - {MANIFEST}),
    }
    with staged_file(os.path.join(folder, MANIFEST)) as temp:
        with open(temp, "w", encoding="utf-8") as stream:
            json.dump(manifest, stream, indent=2)
            stream.write("\n")


def add_to_manifest(folder, command, files):
    """Add ``files`` to the manifest of ``folder``, a folder that ``command`` writes into as it
    goes (a campaign's): the files of its manifest so far, if it is ``command``'s, and these."""
    manifest = read_manifest(folder)
    earlier = manifest["files"] if manifest is not None and manifest["command"] == command else []
    write_manifest(folder, command, [*earlier, *files])


def check_replaceable(folder, command, force=False, option="--out", shown=None):
    """Refuse an existing, non-empty ``folder`` that ``command`` may not replace or write into:
    one without our manifest, one holding a file its manifest does not list, or (unless
    ``force``) another command's.

    Raises:
        OutputPathError: one line naming the option, the folder and what is in the way.
    """
    shown = folder if shown is None else shown
    present = [name for name in folder_files(folder) if name != MANIFEST]
    if not present:
        return
    manifest = read_manifest(folder)
    if manifest is None:
        raise OutputPathError(
            f"{option} {shown}: the folder holds files that {PROGRAM} did not write (it has no {MANIFEST}"
            f"{', or an unreadable one' if os.path.lexists(os.path.join(folder, MANIFEST)) else ''}; "
            f"first: {present[0]!r}); name a new or empty folder (nothing was deleted)"
        )
    listed = set(manifest["files"])
    unlisted = [name for name in present if name not in listed]
    if unlisted:
        more = f" and {len(unlisted) - 1} more" if len(unlisted) > 1 else ""
        raise OutputPathError(
            f"{option} {shown}: the folder holds {unlisted[0]!r}{more}, which {PROGRAM} did not write "
            f"(not in its {MANIFEST}); move it, or name a new or empty folder (nothing was deleted)"
        )
    if manifest["command"] != command and not force:
        raise OutputPathError(
            f"{option} {shown}: the folder holds the outputs of '{PROGRAM} {manifest['command']}', not of "
            f"'{command}'; name another folder, or add --force to replace it"
        )


def check_output_folder(path, command, option="--out", force=False):
    """Refuse, before any work, an output folder that cannot be written or replaced whole.

    ``path`` must not be an existing file, nor the working folder or one above it; an existing
    folder must be replaceable by ``command`` (:func:`check_replaceable`); its parent must exist
    or be creatable, and be writable (the new folder is written beside it).

    Raises:
        OutputPathError: with a one-line message naming the option and the path.
    """
    target = os.path.realpath(path)  # a symlinked folder: its target is replaced
    if os.path.lexists(target) and not os.path.isdir(target):
        raise OutputPathError(f"{option} {path}: exists and is not a folder")
    cwd = os.path.realpath(os.getcwd())
    if os.path.isdir(target) and (target == cwd or cwd.startswith(target.rstrip(os.sep) + os.sep)):
        raise OutputPathError(f"{option} {path}: is the working folder or holds it; name a new folder")
    if os.path.isdir(target):
        check_replaceable(target, command, force, option, shown=path)
    _check_creatable_in(os.path.dirname(target), option, path)


def check_output_file(path, option="--out"):
    """Refuse, before any work, an output file that cannot be written: an existing folder, a
    folder that is a file or cannot be created, an unwritable place.

    Raises:
        OutputPathError: with a one-line message naming the option and the path.
    """
    target = os.path.realpath(path)
    if os.path.isdir(target) or path.endswith(os.sep):
        raise OutputPathError(f"{option} {path}: is a folder; name a file")
    if os.path.lexists(target) and not os.path.isfile(target):
        raise OutputPathError(f"{option} {path}: exists and is not a plain file")
    _check_creatable_in(os.path.dirname(target), option, path)


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _replace_folder(new, target):
    """Rename folder ``new`` to ``target``, replacing an existing ``target`` folder whole."""
    if not os.path.lexists(target):
        os.rename(new, target)
        return
    parent, name = os.path.split(target)
    aside = tempfile.mkdtemp(prefix=f".{name}.old-", dir=parent)
    old = os.path.join(aside, name)
    os.rename(target, old)
    try:
        os.rename(new, target)
    except BaseException:
        os.rename(old, target)
        os.rmdir(aside)
        raise
    shutil.rmtree(aside, ignore_errors=True)


@contextlib.contextmanager
def staged_folder(out_dir, command, force=False):
    """Write an output folder whole: yields a temporary sibling folder of ``out_dir`` (same
    parent, ``.NAME.tmp-XXXX``) to write into. On leaving the block without an error, the
    manifest (``command`` and every file written) is added, ``out_dir`` is checked once more
    (:func:`check_replaceable`: an earlier folder is replaced only if it is this command's, or
    another's with ``force``, and holds nothing unlisted), and the temporary folder replaces it
    (the earlier one moved aside, the new one renamed in, the old one deleted). On an error or
    interrupt the temporary folder is deleted and ``out_dir`` is as it was. A symlink to a
    folder stays; the folder it points to is replaced.

    Raises:
        OutputPathError: ``out_dir`` may not be replaced (nothing is changed).
    """
    target = os.path.realpath(out_dir)
    parent, name = os.path.split(target)
    existing = _nearest_existing(parent)
    os.makedirs(parent, exist_ok=True)
    try:
        temp = tempfile.mkdtemp(prefix=f".{name}.tmp-", dir=parent)
    except BaseException:
        _remove_made_folders(parent, existing)
        raise
    try:
        yield temp
        write_manifest(temp, command, folder_files(temp))
        if os.path.isdir(target):
            check_replaceable(target, command, force, shown=out_dir)
        os.chmod(temp, 0o777 & ~_umask())  # as os.mkdir would make it (mkdtemp's is 0o700)
        _replace_folder(temp, target)
    except BaseException:
        shutil.rmtree(temp, ignore_errors=True)
        _remove_made_folders(parent, existing)
        raise


def _remove_made_folders(folder, existing):
    """Remove the empty folders from ``folder`` up to, not including, ``existing``."""
    while folder != existing and folder.startswith(existing.rstrip(os.sep) + os.sep):
        try:
            os.rmdir(folder)
        except OSError:
            return
        folder = os.path.dirname(folder)


@contextlib.contextmanager
def staged_file(path):
    """Write one file whole: yields a temporary file's path in ``path``'s folder (created if
    needed, and removed again if the write fails and it was created for it); on success it
    replaces ``path`` by ``os.replace`` (a symlink: the file it points to)."""
    target = os.path.realpath(path)
    folder, name = os.path.split(target)
    created = _nearest_existing(folder)
    os.makedirs(folder, exist_ok=True)
    try:
        handle, temp = tempfile.mkstemp(prefix=f".{name}.tmp-", dir=folder)
    except BaseException:
        _remove_made_folders(folder, created)
        raise
    os.close(handle)
    try:
        yield temp
        os.chmod(temp, 0o666 & ~_umask())
        os.replace(temp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(temp)
        _remove_made_folders(folder, created)
        raise
