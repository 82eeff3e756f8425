"""Deterministic, atomic ``.npz`` files for the task banks (:mod:`envs.task_bank`,
:mod:`envs.planning_tasks`): the same arrays give the same bytes on any machine (fixed zip
timestamps and permissions, no pickles), and a reader never sees a half-written file (a
temporary file renamed into place)."""
from __future__ import annotations

import io
import os
import zipfile
from pathlib import Path

import numpy as np

#: The timestamp of every member (zip's earliest), so a build does not depend on the clock.
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def write_npz(path, members: dict[str, np.ndarray]) -> Path:
    """Write ``members`` (name -> array; ``allow_pickle=False`` arrays only) as ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name, arr in members.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, buf.getvalue())
    os.replace(tmp, path)
    return path
