"""Writing and reading results: parquet with metadata, JSON summaries, TOML, atomic writes."""
from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

META_KEY = b"mmauv_jax"


def versions() -> dict[str, str]:
    import jax

    from mmauv_jax import __version__

    return {"mmauv_jax": __version__, "jax": jax.__version__, "numpy": np.__version__,
            "pandas": pd.__version__}


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write to a temporary file in the same folder, then rename: never a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.chmod(tmp, file_mode())  # mkstemp makes 0600; give the usual umask-based mode
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def file_mode() -> int:
    """0o666 minus the process umask (what open() would give a new file)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def write_parquet(df: pd.DataFrame, path: str | Path, metadata: Mapping[str, Any] | None = None) -> None:
    """DataFrame to parquet (atomically), with `metadata` as JSON under the b'mmauv_jax' key."""
    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[META_KEY] = json.dumps(jsonable(metadata or {}), sort_keys=True).encode()
    table = table.replace_schema_metadata(meta)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write_bytes(path, sink.getvalue().to_pybytes())


def read_parquet_metadata(path: str | Path) -> dict[str, Any]:
    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta.get(META_KEY, b"{}"))


def jsonable(obj):
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else (None if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def write_json(obj: Any, path: str | Path) -> None:
    atomic_write_bytes(path, (json.dumps(jsonable(obj), indent=2, sort_keys=True) + "\n").encode())


def _plain(v):
    """NumPy scalars and arrays as Python values, tuples as lists: what tomli-w writes."""
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        return _plain(v.tolist())
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def dumps_toml(tables: Mapping[str, Mapping[str, Any]]) -> str:
    """Nested dict of tables (values may be tables, NumPy values allowed) to TOML text, by
    tomli-w; floats keep every digit (repr), inf and nan are written as TOML's inf and nan."""
    import tomli_w

    return tomli_w.dumps(_plain(tables))


def write_toml(tables: Mapping[str, Mapping[str, Any]], path: str | Path) -> None:
    atomic_write_bytes(path, dumps_toml(tables).encode())
