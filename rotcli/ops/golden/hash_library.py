"""Hash library mode (as pytest-mpl's): one hash per picture in a JSON file instead of baseline images.

``rotcli render ... --hash-library FILE.json`` checks each picture's pixel
hash (:func:`pixels_hash`: SHA-256 of the decoded 8-bit RGB pixels and their
shape, so the PNG's provenance text does not enter it) against the entry the
library holds under the picture's name (:func:`key_for`: its path relative to
``--out-dir``, i.e. the input's ``--name``; its file name for ``-o``). The file
(:func:`dumps`: sorted keys, two-space indent, one final newline, so the same
entries always give the same bytes and a repository can commit it) is

.. code-block:: text

    {
      "hashes": {
        "chair.png": {"camera": {...}, "gl_renderer": "llvmpipe (...)", "sha256": "64 hex digits"},
        ...
      },
      "schema": "rotcli-hash-library/1"
    }

``camera`` is the camera the picture was drawn with (as in a PNG's provenance,
:mod:`rotcli.ops.render.provenance`): the next picture of that name is drawn
with it, so a scale or a move of the asset changes the hash.

Rules (:func:`check_picture`):

- an equal hash passes; no baseline image is read;
- a different hash fails and an absent one is ``missing`` (the hash decides,
  as in pytest-mpl's hybrid mode); only then, with ``--golden``/``--golden-dir``,
  the baseline is read and compared to make the diff and triptych (the record
  and message say when there is none);
- ``--update-golden=SCOPE`` stores hashes with the baseline scopes
  (``missing``: absent entries; ``failed``: also different ones; ``all``:
  every one, drawn with a fitted camera). Baselines are not written in this
  mode. With ``CI`` set a stored hash is a ``ci-write`` record (never a pass;
  exit 1 unless ``--allow-update-in-ci``), as a baseline write is.

The CLI writes the library once, after the batch (:func:`store_entries`),
atomically, and only when an entry changed.
"""

import hashlib
import json
from pathlib import Path

import numpy as np

from rotcli.atomic import write_atomic
from rotcli.errors import InputError, RotcliError

SCHEMA = "rotcli-hash-library/1"


def pixels_hash(pixels):
    """SHA-256 (hex) of ``pixels`` (ndarray, shape (h, w, 3), uint8) and their shape."""
    pixels = np.ascontiguousarray(np.asarray(pixels, dtype=np.uint8))
    digest = hashlib.sha256(f"rgb8 {pixels.shape[1]}x{pixels.shape[0]}\n".encode())
    digest.update(pixels.tobytes())
    return digest.hexdigest()


def load(path):
    """The ``{name: entry}`` of the library at ``path`` (``{}`` when the file does not exist yet).

    Raises
    ------
    InputError
        The file cannot be read or is not a rotcli hash library.
    """
    path = Path(path)
    if not path.exists():
        return {}
    try:
        document = json.loads(path.read_bytes().decode("utf-8"))
        if not isinstance(document, dict) or document.get("schema") != SCHEMA:
            raise ValueError(f'not a rotcli hash library (no "schema": "{SCHEMA}")')
        hashes = document.get("hashes")
        if not isinstance(hashes, dict):
            raise ValueError('no "hashes" object')
        for name, entry in hashes.items():
            if not isinstance(entry, dict) or not _is_sha256(entry.get("sha256")):
                raise ValueError(f"entry {name!r} has no 64-digit sha256")
    except (OSError, ValueError) as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise InputError(f"cannot read hash library {path}: {' '.join(reason.split())}") from None
    return dict(hashes)


def dumps(hashes):
    """The library file's bytes for ``hashes``: the same entries always give the same bytes."""
    document = {"schema": SCHEMA, "hashes": hashes}
    return (json.dumps(document, indent=2, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n").encode()


def store_entries(path, hashes, records):
    """Write the library at ``path`` with the entries ``records`` stored; return whether it was written.

    Each record's ``hash`` block loses its ``entry`` (what the library takes
    for that picture), so the reports hold only the comparison. Unchanged
    libraries are not rewritten.

    Raises
    ------
    OutputError
        The file cannot be written (it keeps its old content).
    """
    stored = {}
    for record in records:
        block = record.get("hash")
        if block is not None:
            entry = block.pop("entry", None)
            if entry is not None:
                stored[block["key"]] = entry
    merged = {**hashes, **stored}
    if merged == hashes:
        return False
    write_atomic(path, dumps(merged))
    return True


def key_for(output, root):
    """The library name of the picture ``output``: its path relative to ``root``, with ``/``."""
    return Path(output).resolve().relative_to(Path(root).resolve()).as_posix()


def judge_hash(actual, expected, scope):
    """Compare a picture's hash with the library's.

    Parameters
    ----------
    actual : str
    expected : str or None
        The library's hash for the picture (``None``: absent).
    scope : str or None
        Update scope (``missing``, ``failed``, ``all``) or ``None``.

    Returns
    -------
    state : str
        ``match``, ``differs`` or ``absent``.
    store : bool
        Whether the library should take ``actual`` for this picture.
    """
    state = "match" if actual == expected else ("absent" if expected is None else "differs")
    store = scope == "all" or (state == "absent" and scope is not None) or (state == "differs" and scope == "failed")
    return state, store


def check_picture(input_path, picture, meshes, matrix, settings, draw):
    """Draw one picture and judge it by its hash; the record (with its ``hash`` block).

    Parameters
    ----------
    input_path : str
    picture : rotcli.ops.golden.render_batch.PictureTask
    meshes : list of trimesh.Trimesh
    matrix : ndarray, shape (4, 4) or None
    settings : rotcli.ops.golden.render_batch.RenderSettings
        With ``hashes``, ``hash_root`` and ``hash_path`` set.
    draw : callable
        ``draw(input_path, picture, meshes, matrix, settings, framing)`` renders
        and writes the picture and returns its :class:`~rotcli.ops.render.render.Picture`.

    Returns
    -------
    dict
        A record (:mod:`rotcli.ops.golden.render_report`) whose ``hash`` is
        ``{"library", "key", "sha256", "expected", "state", "stored",
        "baseline_read", "entry"}`` (``entry``: what the library takes, or ``None``).
    """
    from rotcli.ops.golden import golden, render_report
    from rotcli.ops.render import provenance

    key = key_for(picture.output, settings.hash_root)
    entry = settings.hashes.get(key)
    expected = None if entry is None else entry["sha256"]
    baseline = picture.golden is not None and Path(picture.golden).is_file()
    baseline_read = False
    framing = from_entry = None
    if settings.scope != "all" and entry is not None:
        framing = from_entry = provenance.recorded_camera(entry, picture.views)
    elif settings.scope != "all" and baseline:
        # no entry is a mismatch already: the baseline may be read, and its camera makes the picture comparable
        baseline_read = True
        framing = provenance.recorded_camera(_baseline_fields(picture.golden), picture.views)
    drawn = draw(input_path, picture, meshes, matrix, settings, framing)
    state, store = judge_hash(pixels_hash(drawn.grid), expected, settings.scope)
    if store and from_entry is not None:
        # a replaced entry records the camera fitted to the new geometry, as a rewritten baseline does
        drawn = draw(input_path, picture, meshes, matrix, settings, None)
    actual = pixels_hash(drawn.grid)
    change = _renderer_change(entry)
    result = None
    for stale in (golden.diff_path(picture.output), golden.triptych_path(picture.output)):
        stale.unlink(missing_ok=True)  # an earlier run's: a diff made below is this run's
    if store or state == "match":
        status = "pass" if not store else ("created" if expected is None else "updated")
        message = (
            f"picture hash matches the hash library's entry {key}"
            if not store
            else f"{status} hash library entry {key} in {settings.hash_path}"
        )
    else:
        status = "missing" if state == "absent" else "fail"
        if state == "absent":
            message = (
                f"the hash library {settings.hash_path} has no entry {key}; run the same command with "
                f"--update-golden=missing outside CI, check the picture and commit the library"
            )
        else:
            message = f"picture hash {actual[:16]} differs from the hash library's {str(expected)[:16]} for {key}"
        if change is not None:
            message += f"; {change['message']}"
        if picture.golden is not None:
            baseline_read = baseline_read or baseline
            result = _compare_with_baseline(picture, settings) if baseline else None
            message += (
                f"; no baseline {picture.golden} to make a diff from"
                if result is None
                else f"; baseline {picture.golden}: {result.message}"
            )
    if status in ("created", "updated") and settings.ci:
        record = render_report.ci_write_record(
            input_path,
            picture,
            golden.GoldenResult(status, message),
            allowed=settings.allow_ci_writes,
            what=f"hash library entry {key} in {settings.hash_path}",
        )
    else:
        record = render_report.picture_record(input_path, picture, status, message, result)
    record["renderer_change"] = change
    record["hash"] = {
        "library": str(settings.hash_path),
        "key": key,
        "sha256": actual,
        "expected": expected,
        "state": state,
        "stored": store,
        "baseline_read": baseline_read,
        "entry": _entry(actual, drawn.camera) if store else None,
    }
    return record


def _entry(sha256, camera):
    from rotcli.ops.render.offscreen import gl_strings

    return {"sha256": sha256, "camera": camera, "gl_renderer": gl_strings()["renderer"]}


def _is_sha256(value):
    return isinstance(value, str) and len(value) == 64 and all(c in "0123456789abcdef" for c in value)


def _baseline_fields(path):
    from rotcli.ops.render import provenance

    try:
        return provenance.read(path)
    except RotcliError:
        return {}  # the comparison reports the unreadable baseline


def _renderer_change(entry):
    """``{"baseline", "current", "message"}`` when the entry was made by another GL renderer, else ``None``."""
    from rotcli.ops.render.offscreen import gl_strings

    if not entry or not isinstance(entry.get("gl_renderer"), str):
        return None
    current = gl_strings()["renderer"]
    if entry["gl_renderer"] == current:
        return None
    message = (
        f"renderer changed: the hash was made by {entry['gl_renderer']!r}, this picture by {current!r} "
        f"(a hash differs for any pixel a renderer draws differently)"
    )
    return {"baseline": entry["gl_renderer"], "current": current, "message": message}


def _compare_with_baseline(picture, settings):
    """Compare the picture with its baseline for the diff and numbers (a :class:`GoldenResult`, never written to).

    The hash already decided; this only explains the mismatch. The diff and
    triptych are written whenever the sizes agree, even within thresholds.
    """
    from rotcli.ops.golden import compare, golden

    report = compare.compare_files(picture.golden, picture.output, settings.limits, background=settings.background)
    diff = triptych = None
    if report.mean_error is not None:
        diff, triptych = golden.diff_path(picture.output), golden.triptych_path(picture.output)
        golden._write_failure_images(  # the golden check's own diff and triptych
            Path(picture.golden), Path(picture.output), report, settings.limits, settings.background, diff, triptych
        )
    suffix = f"; diff image {diff}" if diff is not None else ""
    return golden.GoldenResult(report.verdict, f"{report.message}{suffix}", report, diff, triptych)
