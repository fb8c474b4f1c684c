"""The user's own presets: where they live, listing them next to the shipped ones, saving safely.

User presets are YAML files written by :func:`nrotor_core.presets.dump_preset` into
:func:`user_preset_dir` (``$NROTOR_PRESET_DIR``, else ``~/.config/nrotor-lab/presets``).
A preset's file name is its name plus ``.yaml``; names are checked so that a name can
never point outside that folder, and a shipped preset is never overwritten.
:func:`resolve_preset` turns what a user types (a file, or a shipped or saved preset's
name) into a file, the same way for every ``nrotor`` command and for ``nrotor-lab``.
"""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .errors import PresetError
from .presets import dump_preset

#: The presets shipped with nrotor-lab (``presets/`` next to the package in a source checkout).
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "presets"
NAME_PATTERN = re.compile(r"^[A-Za-z0-9 _.\-]{1,64}$")
SUFFIX = ".yaml"


@dataclass(frozen=True)
class PresetEntry:
    """One preset file: ``name`` (the file name without ``.yaml``), ``path``, and whether the user saved it."""

    name: str
    path: Path
    user: bool

    @property
    def label(self) -> str:
        """How a list shows it: shipped presets by name, the user's marked ``(saved)``."""
        return f"{self.name} (saved)" if self.user else self.name


def user_preset_dir() -> Path:
    """Folder of the user's presets: ``$NROTOR_PRESET_DIR`` or ``~/.config/nrotor-lab/presets``."""
    env = os.environ.get("NROTOR_PRESET_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    return Path(base) / "nrotor-lab" / "presets"


def check_name(name) -> str:
    """``name`` if it is a valid preset name, else :class:`PresetError` saying why.

    Valid: 1-64 characters from ``A-Z a-z 0-9 space _ . -``, no ``..``, not starting
    with a dot or a space and not ending with a space or a dot (so no hidden files, no
    path tricks, and the same name on every file system).
    """
    if not isinstance(name, str):
        raise PresetError(f"a preset name must be text, got {type(name).__name__}")
    if "/" in name or "\\" in name or os.sep in name:
        raise PresetError(f"a preset name may not contain a path separator, got {name!r}")
    if ".." in name:
        raise PresetError(f"a preset name may not contain '..', got {name!r}")
    if not NAME_PATTERN.match(name):
        bad = sorted({ch for ch in name if not re.match(r"[A-Za-z0-9 _.\-]", ch)})
        why = f"it contains {''.join(bad)!r}" if bad else f"it has {len(name)} characters"
        raise PresetError(f"a preset name must be 1-64 characters from letters, digits, space, _ . - ({why})")
    if name[0] in ". " or name[-1] in ". ":
        raise PresetError(f"a preset name may not start with a dot or a space or end with one, got {name!r}")
    return name


def _entries(folder: Path, user: bool) -> list[PresetEntry]:
    if not folder.is_dir():
        return []
    return [PresetEntry(p.stem, p, user) for p in sorted(folder.glob(f"*{SUFFIX}"), key=lambda p: p.stem.lower())
            if p.is_file() and not p.name.startswith(".")]  # fmt: skip


def list_presets(shipped_dir=SHIPPED_DIR, user_dir=None) -> list[PresetEntry]:
    """Shipped presets (sorted by name), then the user's (in ``user_dir``, default
    :func:`user_preset_dir`); a user file named like a shipped one is left out."""
    shipped = _entries(Path(shipped_dir), user=False)
    taken = {e.name.lower() for e in shipped}
    user = [e for e in _entries(Path(user_dir) if user_dir is not None else user_preset_dir(), user=True)
            if e.name.lower() not in taken]  # fmt: skip
    return shipped + user


def resolve_preset(arg, shipped_dir=SHIPPED_DIR) -> Path:
    """The preset file that ``arg`` names: a file path, or a shipped or saved preset's name.

    Tried in order: ``arg`` as a file; a preset whose name (or list label, e.g.
    ``"fast (saved)"``) is ``arg`` with or without ``.yaml``, shipped ones before
    the user's; the same without regard to case, where that is one preset; a
    shipped preset in a subfolder, by its path under the shipped folder
    (``discussion/bi``, or as the README writes it from the repository,
    ``presets/discussion/bi.yaml``, from any working folder) or by its bare name
    where one subfolder has it (``bi``); ``arg`` as something else that exists (a
    folder: :func:`~nrotor_core.presets.load_preset` then says why it cannot be read).

    Parameters
    ----------
    arg : str or os.PathLike
        What the user typed, e.g. ``presets/hexa_x.yaml``, ``hexa_x`` or ``hexa_x.yaml``.
    shipped_dir : path, optional
        Folder of the shipped presets (default :data:`SHIPPED_DIR`).

    Returns
    -------
    Path

    Raises
    ------
    PresetError
        Nothing of that name; the message lists the known names (saved ones
        marked ``(saved)``).
    """
    text = os.fspath(arg)
    path = Path(text).expanduser()
    if text and path.is_file():
        return path
    entries = list_presets(shipped_dir)
    known = ", ".join(e.label for e in entries) or "none"
    if not text:
        raise PresetError(f"a preset file or name is needed, got an empty text (known: {known})")
    wanted = {text, text.removesuffix(SUFFIX)}
    for entry in entries:
        if entry.name in wanted or entry.label in wanted:
            return entry.path
    folded = {text.casefold(), text.casefold().removesuffix(SUFFIX)}
    matches = [e for e in entries if e.name.casefold() in folded or e.label.casefold() in folded]
    if len(matches) == 1:
        return matches[0].path
    nested = _nested_shipped(text, Path(shipped_dir))
    if nested is not None:
        return nested
    if path.exists():
        return path
    deeper = [f"{p.parent.name}/{p.stem}" for p in _subfolder_presets(Path(shipped_dir))]
    known = ", ".join([e.label for e in entries] + deeper) or "none"
    raise PresetError(f"no such preset file, and no shipped or saved preset of that name (known: {known})",
                      source=text)  # fmt: skip


def _subfolder_presets(shipped_dir: Path) -> list[Path]:
    """The shipped presets one folder down (``discussion/*.yaml``), sorted by folder and name."""
    if not shipped_dir.is_dir():
        return []
    found = [p for p in shipped_dir.glob(f"*/*{SUFFIX}") if p.is_file() and not p.name.startswith(".")]
    return sorted(found, key=lambda p: (p.parent.name.lower(), p.stem.lower()))


def _nested_shipped(text: str, shipped_dir: Path) -> Path | None:
    """A shipped preset in a subfolder that ``text`` names (see :func:`resolve_preset`), or None."""
    deeper = _subfolder_presets(shipped_dir)
    rel = text.replace("\\", "/").removeprefix("./").removeprefix(f"{shipped_dir.name}/")
    rel = rel if rel.casefold().endswith(SUFFIX) else rel + SUFFIX
    by_path = [p for p in deeper if f"{p.parent.name}/{p.name}".casefold() == rel.casefold()]
    if len(by_path) == 1:
        return by_path[0]
    if "/" in rel:
        return None
    by_name = [p for p in deeper if p.name.casefold() == rel.casefold()]
    return by_name[0] if len(by_name) == 1 else None


def save_user_preset(preset, name: str, overwrite: bool = False, *, shipped_dir=SHIPPED_DIR, user_dir=None) -> Path:
    """Write ``preset`` as the user preset ``name`` (in ``user_dir``, default
    :func:`user_preset_dir`); returns its path.

    The file is written to a temporary file in the same folder, flushed to disk
    (``fsync``) and then moved into place, so a crash never leaves half a preset.

    Raises
    ------
    PresetError
        The name is invalid, names a shipped preset, or exists and ``overwrite``
        is false; or the folder cannot be written.
    """
    check_name(name)
    shipped = {e.name.lower() for e in _entries(Path(shipped_dir), user=False)}
    if name.lower() in shipped:
        raise PresetError(f"'{name}' is a shipped preset and cannot be overwritten; choose another name")
    folder = Path(user_dir) if user_dir is not None else user_preset_dir()
    try:
        if Path(shipped_dir).resolve() == folder.resolve():
            raise PresetError(f"the user preset folder {folder} is the shipped presets' folder; set NROTOR_PRESET_DIR")
    except OSError:
        pass
    target = folder / f"{name}{SUFFIX}"
    exists = any(p.stem.lower() == name.lower() for p in folder.glob(f"*{SUFFIX}")) if folder.is_dir() else False
    if exists and not overwrite:
        raise PresetError(f"a preset named '{name}' already exists; confirm to overwrite it")
    if exists:  # keep the spelling already on disk (case-insensitive file systems)
        target = next(p for p in folder.glob(f"*{SUFFIX}") if p.stem.lower() == name.lower())
    text = dump_preset(preset)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=SUFFIX, dir=folder)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            if overwrite:
                os.replace(tmp, target)
            else:
                # no-clobber: link fails if someone created the name meanwhile
                try:
                    os.link(tmp, target)
                except FileExistsError:
                    raise PresetError(f"a preset named '{name}' already exists; confirm to overwrite it") from None
                except OSError:  # file systems without hard links
                    if target.exists():
                        raise PresetError(f"a preset named '{name}' already exists; confirm to overwrite it") from None
                    os.replace(tmp, target)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        try:
            dfd = os.open(folder, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
        except OSError:
            pass
    except PresetError:
        raise
    except OSError as err:
        raise PresetError(f"cannot save the preset in {folder} ({err.strerror})") from None
    return target
