"""The output folder of a command (`--out`): never overwritten silently.

Every command that writes a folder calls `prepare_out_dir` before any compute. A folder that
exists and holds anything is refused (ConfigError, exit 2) unless the user says what to do with
it: `--force` replaces the files the command writes there (removed first, so no file of an
earlier run is left next to the new ones; other files stay), `--resume` (or the command's own
flag, e.g. `report --reuse`) finishes or reuses what is there. A missing or empty folder is
simply used.

    out = prepare_out_dir(args.out, args.force, command="tune", owned=TUNE_FILES)
"""
from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path

from mmauv_jax.config.loading import ConfigError

SHOWN = 4  # entries named in the refusal


def prepare_out_dir(path: str | Path, force: bool = False, resume: bool | None = None, *,
                    command: str, owned: Sequence[str] = (), conflicts: Sequence[str] | None = None,
                    resume_flag: str = "--resume", create: bool = True) -> Path:
    """Make `path` the output folder of `mmauv COMMAND`; returns it as a Path (created if `create`).

    `owned`: names or glob patterns (relative to the folder) of what the command writes there;
    `--force` removes the matches first (files and folders). `conflicts`: the entries that make
    the folder "taken" (default: any entry at all; `merge` writes into its sweep's folder, so only
    its final files count). `resume`: None when the command has no resume flag; False/True its
    value (True: the folder is used as it is, the command checks what it holds). `resume_flag`
    names that flag in the message."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    if force and resume:
        raise ConfigError(f"mmauv {command}: give {resume_flag} (keep what {out} holds) or --force "
                          "(replace it), not both")
    taken = _entries(out, conflicts)
    if taken and not resume:
        if not force:
            shown = ", ".join(taken[:SHOWN]) + (f" and {len(taken) - SHOWN} more" if len(taken) > SHOWN else "")
            how = f"pass --force to replace the files `mmauv {command}` writes there"
            if resume is not None:
                how = f"pass {resume_flag} to {'reuse' if resume_flag == '--reuse' else 'finish'} " \
                      f"what is there, {how[5:]}"
            raise ConfigError(f"mmauv {command}: --out {out} already exists and is not empty "
                              f"(it holds {shown}): {how}, or choose another --out")
        for name in _entries(out, owned):
            target = out / name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            else:
                target.unlink()
    if create:
        out.mkdir(parents=True, exist_ok=True)
    return out


def _entries(out: Path, patterns: Sequence[str] | None) -> list[str]:
    """Names of the folder's entries (sorted) matching any of `patterns` (None: every entry)."""
    if not out.is_dir():
        return []
    if patterns is None:
        return sorted(p.name for p in out.iterdir())
    return sorted({p.name for pat in patterns for p in out.glob(pat)})
