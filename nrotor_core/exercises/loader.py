"""Loading a student's file and calling the functions in it, with one-line messages.

A student's file is plain Python that the lab imports and calls many times. Everything that
can go wrong is reported as an :class:`ExerciseError` whose message is one printable line
naming the file and line (``my_eom.py:42: ...``), never a traceback:

* :func:`load_exercise` imports the file as a fresh module object on every call (the file is
  compiled here, not found through ``sys.path``, so an edited file is read again and two
  files of the same name never shadow each other). A syntax error, an exception while the
  file runs (a failed ``import``, a typo at module level) and a missing or wrongly declared
  function each get their message.
* :func:`require_function` finds a module-level function and checks that it can be called
  with the arguments the lab passes (by name, as the templates declare them).
* :func:`call_checked` calls it with copies of the inputs and checks the result's shape and
  finiteness; an exception raised inside the student's code is reported at the line in the
  student's file where it happened.
"""

from __future__ import annotations

import ast
import errno
import inspect
import itertools
import os
import sys
import traceback
import types
from pathlib import Path

import numpy as np

from ..errors import NRotorError, escape_text
from ..files import FileRefused, read_regular_file

#: the largest student file read [bytes]: a source file, not a data set
MAX_SOURCE_BYTES = 1_000_000
_counter = itertools.count(1)


class ExerciseError(NRotorError, ValueError):
    """A student's file cannot be loaded, or a function in it failed or returned something wrong.

    Attributes
    ----------
    source : str or None
        The file (as given), or None for a module passed in.
    line : int or None
        The 1-based line in ``source`` the message is about.
    detail : str
        The message without the location.
    """

    def __init__(self, detail: str, source=None, line: int | None = None):
        self.source = None if source is None else str(source)
        self.line = line
        self.detail = detail
        where = escape_text(self.source) if self.source else ""
        if where and line:
            where += f":{line}"
        super().__init__(f"{where}: {escape_text(detail)}" if where else escape_text(detail))


# ----------------------------------------------------------------------------- loading
def source_name(module: types.ModuleType) -> str:
    """The file a loaded exercise came from (or the module's name)."""
    return getattr(module, "__file__", None) or module.__name__


def read_source(path: Path) -> bytes:
    """The bytes of the student's file ``path``; ExerciseError if it is missing, not a regular
    file (a named pipe or a device is refused at once: reading one could block or never end),
    larger than :data:`MAX_SOURCE_BYTES` or unreadable (a file named in the dashboard is checked
    so before it replaces what flies). At most ``MAX_SOURCE_BYTES + 1`` bytes are read."""
    try:
        return read_regular_file(path, MAX_SOURCE_BYTES)
    except FileRefused as err:
        if err.reason == "not regular":
            raise ExerciseError(f"is {err.detail}, not a regular file", path) from None
        if err.reason == "too large":
            raise ExerciseError(f"is larger than {MAX_SOURCE_BYTES // 1000} kB: is it really a Python file?",
                                path) from None  # fmt: skip
        if err.detail == os.strerror(errno.ENOENT):
            raise ExerciseError("no such file", path) from None
        raise ExerciseError(f"cannot be read: {err.detail}", path) from None


def load_exercise(source) -> types.ModuleType:
    """The student's file ``source`` (a path) as a new module object; a module is returned as is.

    The file is read, compiled and run in a fresh module named ``nrotor_exercise_<n>`` that is
    not left in ``sys.modules`` (it is there only while the file runs, for the sake of
    ``dataclasses`` and the like), so every call reads the file again.

    Raises
    ------
    ExerciseError
        The file is missing, not a regular file, too large or not UTF-8 text; it has a syntax
        error (with its line); or running it raised an exception (with the line in the file
        where it happened and the exception's own message).
    """
    if isinstance(source, types.ModuleType):
        return source
    if not isinstance(source, (str, Path)) or not str(source):
        raise ExerciseError(f"the exercise must be a file path or a module, got {type(source).__name__}")
    path = Path(source)
    raw = read_source(path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = raw[: err.start].count(b"\n") + 1
        raise ExerciseError(f"is not UTF-8 text (byte {err.start})", path, line) from None
    try:
        code = compile(text, str(path), "exec", dont_inherit=True)
    except SyntaxError as err:
        shown = (err.text or "").strip()
        detail = f"syntax error: {err.msg}" + (f" in `{shown[:80]}`" if shown else "")
        raise ExerciseError(detail, path, err.lineno) from None
    except ValueError as err:  # e.g. a NUL byte in the source
        raise ExerciseError(f"cannot be compiled: {err}", path) from None
    name = f"nrotor_exercise_{next(_counter)}"
    module = types.ModuleType(name, f"the exercise file {path}")
    module.__file__ = str(path)
    module.__source_text__ = text
    sys.modules[name] = module
    try:
        exec(code, module.__dict__)
    except (Exception, SystemExit) as err:  # noqa: BLE001 - the student's file may raise anything
        raise ExerciseError(f"running the file failed: {describe_exception(err)}", path,
                            _student_line(err, str(path))) from None  # fmt: skip
    finally:
        sys.modules.pop(name, None)
    return module


def describe_exception(err: BaseException) -> str:
    """``TypeName: message`` of an exception (the message shortened; its line breaks and control
    characters are escaped where the text is shown, :func:`~nrotor_core.errors.escape_text`)."""
    message = str(err).strip()
    text = f"{type(err).__name__}: {message}" if message else type(err).__name__
    return text if len(text) <= 300 else text[:297] + "..."


def _student_frame(err: BaseException, filename: str):
    """The innermost traceback frame in ``filename``, or None."""
    frames = [f for f in traceback.extract_tb(err.__traceback__) if f.filename == filename]
    return frames[-1] if frames else None


def _student_line(err: BaseException, filename: str) -> int | None:
    frame = _student_frame(err, filename)
    return frame.lineno if frame else None


def definition_lines(module: types.ModuleType) -> dict:
    """``{name: line}`` of the module-level assignments and definitions in the file's text."""
    text = getattr(module, "__source_text__", None)
    if text is None:
        try:
            text = inspect.getsource(module)
        except (OSError, TypeError):
            return {}
    try:
        tree = ast.parse(text)
    except SyntaxError:
        return {}
    lines = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            lines[node.name] = node.lineno
        elif isinstance(node, ast.Assign):
            for target in node.targets:
                if isinstance(target, ast.Name):
                    lines[target.id] = node.lineno
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            lines[node.target.id] = node.lineno
    return lines


# ----------------------------------------------------------------------------- functions
def has_function(module: types.ModuleType, name: str) -> bool:
    """Whether the module defines ``name`` (anything callable, at module level)."""
    return callable(getattr(module, name, None))


def require_function(module: types.ModuleType, name: str, params: tuple[str, ...], *, hint: str = ""):
    """The module-level function ``name``, checked to take the positional arguments ``params``.

    Raises
    ------
    ExerciseError
        It is missing, not callable, or cannot be called as ``name(*params)`` (the message
        shows the signature found and the one the lab calls).
    """
    source = source_name(module)
    wanted = f"{name}({', '.join(params)})"
    func = getattr(module, name, None)
    if func is None:
        raise ExerciseError(f"defines no function {name}: the lab calls {wanted}" + (f" ({hint})" if hint else ""),
                            source)  # fmt: skip
    line = definition_lines(module).get(name)
    if not callable(func):
        raise ExerciseError(f"{name} is a {type(func).__name__}, not a function: the lab calls {wanted}", source, line)
    try:
        signature = inspect.signature(func)
    except (TypeError, ValueError):
        return func  # a builtin or a compiled function: nothing to read
    try:
        signature.bind(*params)
    except TypeError:
        raise ExerciseError(f"{name}{signature} cannot be called as {wanted}: it must take these "
                            f"{len(params)} arguments, in this order", source, line) from None  # fmt: skip
    return func


def _fmt(values, digits: int = 6) -> str:
    a = np.asarray(values, dtype=float).ravel()
    return "[" + ", ".join(f"{v:.{digits}g}" for v in a) + "]"


def describe_inputs(inputs: dict) -> str:
    """``name = [..], ...`` of a call's array and number inputs, for a message."""
    parts = []
    for key, value in inputs.items():
        if isinstance(value, (int, float, np.floating)):
            parts.append(f"{key} = {value:.6g}")
        else:
            try:
                parts.append(f"{key} = {_fmt(value)}")
            except (TypeError, ValueError):
                parts.append(f"{key} = {type(value).__name__}")
    return ", ".join(parts)


def call_checked(func, name: str, args: tuple, shape: tuple, *, source: str, shown: dict, what: str = "",
                 copy: bool = True) -> np.ndarray:  # fmt: skip
    """``func(*args)`` as a float array of ``shape``, every element finite.

    Array arguments are copied first (a function that changes its input in place cannot
    change the lab's data). ``shown`` are the inputs named in a message (``{"full_state":
    ..., "thrusts": ...}``); ``what`` says what the result is (``"12 numbers
    [p_dot, p_ddot, psi_dot, psi_ddot]"``).

    Raises
    ------
    ExerciseError
        The function raised (reported at the line of the student's file where it did; a
        ``NotImplementedError`` says the function is not written yet), or it returned
        something that is not ``shape`` numbers, or a NaN or infinity (naming the element).
    """
    if copy:
        args = tuple(np.array(a, dtype=float) if isinstance(a, np.ndarray) else a for a in args)
    try:
        out = func(*args)
    except NotImplementedError as err:
        frame = _student_frame(err, source)
        other = frame.name if frame and frame.name not in (name, "<module>") else None
        what = f"{name} calls {other}, which is not written yet" if other else f"{name} is not written yet"
        raise ExerciseError(f"{what}: write it and delete the `raise NotImplementedError` line", source,
                            frame.lineno if frame else None) from None  # fmt: skip
    except Exception as err:  # noqa: BLE001 - whatever the student's code raises is reported
        frame = _student_frame(err, source)
        inside = f" in {frame.name}" if frame and frame.name not in (name, "<module>") else ""
        raise ExerciseError(f"{name} raised {describe_exception(err)}{inside}; input: {describe_inputs(shown)}",
                            source, frame.lineno if frame else None) from None  # fmt: skip
    what = what or f"{int(np.prod(shape))} numbers"
    if out is None:
        raise ExerciseError(f"{name} returned None (no `return`?): it must return {what}, shape {shape}", source)
    try:
        arr = np.asarray(out, dtype=float)
    except (TypeError, ValueError):
        raise ExerciseError(f"{name} returned {type(out).__name__}, not numbers: it must return {what}, shape "
                            f"{shape}", source) from None  # fmt: skip
    if np.iscomplexobj(out):
        raise ExerciseError(f"{name} returned complex numbers: it must return {what} (real), shape {shape}", source)
    if arr.shape != shape:
        hint = " (a column vector: return a flat array, e.g. np.ravel(...))" if arr.size == int(np.prod(shape)) else ""
        raise ExerciseError(f"{name} returned shape {arr.shape}{hint}: it must return {what}, shape {shape}; "
                            f"input: {describe_inputs(shown)}", source)  # fmt: skip
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        index = ", ".join(str(int(i)) for i in bad)
        raise ExerciseError(f"{name} returned {arr[tuple(bad)]} at [{index}] (not a finite number); input: "
                            f"{describe_inputs(shown)}", source)  # fmt: skip
    return arr
