"""Read a mission file into a :class:`fleetsync.mission.spec.Mission`, with one clear message on error.

Every failure becomes :class:`fleetsync.mission.errors.BadInput` whose message names the file, the
field path (``vehicles[3].limits.v_max``) or the YAML line and column, and what is wrong.
Hostile input is bounded: the file size, the expanded node count of the YAML graph (aliases
can make a small file describe a huge document) and the nesting depth are limited.
"""

from __future__ import annotations

import difflib
import functools
from collections.abc import Hashable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TypeAlias

import yaml
from pydantic import BaseModel, ValidationError

from fleetsync.mission.errors import BadInput
from fleetsync.mission.spec import Mission, MissionFieldError, MissionFieldErrors

if TYPE_CHECKING:
    from pydantic_core import ErrorDetails

__all__ = ["format_location", "load_mission", "mission_from_dict", "mission_from_text"]

MAX_FILE_BYTES = 5 * 1024 * 1024
MAX_NODES = 200_000
MAX_DEPTH = 40

#: A pydantic error location: field names, mapping keys and list indices.
Loc: TypeAlias = tuple[str | int, ...]


def format_location(loc: tuple[object, ...]) -> str:
    """Turn a pydantic location tuple into ``vehicles[3].limits.v_max``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


#: libyaml's parser where PyYAML was built with it (the wheels are), else PyYAML's own: the same
#: nodes and marks, but the pure-Python composer took 0.15 s of a reused run's 0.9 s on the
#: main example's 1242 nodes, and the file was composed twice
_SafeLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _NoDuplicatesLoader(_SafeLoader):  # type: ignore[misc,valid-type]
    """SafeLoader that rejects duplicate mapping keys (a silent overwrite otherwise)."""


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode) -> dict[Hashable, object]:
    seen: set[object] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hashable = key in seen
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, "a mapping key must be a plain value", key_node.start_mark
            ) from None
        if hashable:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key '{key}'", key_node.start_mark
            )
        seen.add(key)
    return loader.construct_mapping(node, deep=True)


_NoDuplicatesLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping
)


def _graph_size(node: yaml.Node, source: str) -> None:
    """Bound the expanded size and depth of a composed YAML graph, counting shared nodes
    once per reference, so that alias bombs are refused before they are built."""
    sizes: dict[int, int] = {}

    def size(n: yaml.Node, depth: int) -> int:
        if depth > MAX_DEPTH:
            raise BadInput(f"{source}: the YAML nests deeper than {MAX_DEPTH} levels")
        key = id(n)
        if key in sizes:
            return sizes[key]
        if isinstance(n, yaml.SequenceNode):
            total = 1 + sum(size(c, depth + 1) for c in n.value)
        elif isinstance(n, yaml.MappingNode):
            total = 1 + sum(size(k, depth + 1) + size(v, depth + 1) for k, v in n.value)
        else:
            total = 1
        if total > MAX_NODES:
            raise BadInput(f"{source}: the YAML expands to more than {MAX_NODES} values")
        sizes[key] = total
        return total

    size(node, 0)


def _parse_yaml(text: str, source: str) -> object:
    loader = _NoDuplicatesLoader(text)
    try:
        # composed once: the graph is measured before anything is built from it
        node = loader.get_single_node()
        if node is None:
            raise BadInput(f"{source}: the file is empty; a mission needs at least 'vehicles'")
        _graph_size(node, source)
        return loader.construct_document(node)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        what = exc.problem or exc.context or "invalid YAML"
        raise BadInput(f"{source}: YAML syntax error{where}: {what}") from None
    except yaml.YAMLError as exc:
        raise BadInput(f"{source}: not valid YAML: {exc}") from None
    except RecursionError:
        raise BadInput(f"{source}: the YAML nests too deeply") from None
    finally:
        loader.dispose()


def _model_at(loc: Loc) -> type[BaseModel] | None:
    """The pydantic model class that owns the last key of ``loc`` (for suggestions).

    A string in ``loc`` that is no field is a discriminated union's tag (``box`` in
    ``obstacles.2.box.size``: the member whose ``type`` is that tag) or a mapping's key (a
    vehicle name in ``following.initial_offsets.uav8.position``: the same model).
    """
    candidates, _ = _models_along(loc[:-1])
    return candidates[0] if len(candidates) == 1 else None


def _models_along(parts: Loc) -> tuple[list[type[BaseModel]], str]:
    """The models that can hold the value at ``parts`` (several: a union's members), and
    the name of the last field on the way (``network``, ``obstacles``, ``model``)."""
    candidates: list[type[BaseModel]] = [Mission]
    field = ""
    for part in parts:
        if isinstance(part, int):
            continue
        tagged = [m for m in candidates if _tag(m) == part] if len(candidates) > 1 else []
        owner = next((m for m in candidates if part in m.model_fields), None)
        if tagged:  # a union's tag first: ``schedule`` is a tag and a field of that member
            candidates = tagged
        elif owner is not None:
            candidates = _models_in(owner.model_fields[part].annotation)
            field = str(part)
        if not candidates:
            return [], field
    return candidates, field


#: Sections of the mission whose union tag is not shown in a path: ``network`` was one model
#: holding every type's keys before each type had its own, and its paths stay
#: ``network.range_m`` (obstacles keep theirs: ``obstacles[0].box.size``).
_UNTAGGED_SECTIONS = frozenset({"network"})


def _shown(loc: Loc) -> Loc:
    """``loc`` without the union tag of a section of :data:`_UNTAGGED_SECTIONS`."""
    if len(loc) >= 2 and loc[0] in _UNTAGGED_SECTIONS and loc[1] in _union_tags():
        return (loc[0], *loc[2:])
    return loc


def _unknown_key(loc: Loc, path: str) -> str:
    """The message of a key the model at ``loc`` does not have: the key of another member
    of the same union (``network.range_m`` on a lossy network) says so; a close field name
    is suggested, else the valid keys are listed."""
    key = str(loc[-1]) if loc else ""
    model = _model_at(loc)
    if model is None:
        return f"{path}: unknown key '{key}'"
    keys = ", ".join(model.model_fields)
    tag = _tag(model)
    members, field = _models_along(loc[:-2]) if len(loc) >= 2 and loc[-2] == tag else ([], "")
    owners = [str(_tag(m)) for m in members if m is not model and key in m.model_fields]
    if owners:
        types = " or ".join((", ".join(owners[:-1]), owners[-1])) if owners[1:] else owners[0]
        return (
            f"{path}: not a field of {field} type {tag}; did you mean type: {types}? "
            f"(the keys of {tag} are {keys})"
        )
    close = difflib.get_close_matches(key, list(model.model_fields), n=1, cutoff=0.5)
    hint = f"did you mean '{close[0]}'?" if close else f"valid keys are {keys}"
    return f"{path}: unknown key '{key}'; {hint}"


def _tag(model: type[BaseModel]) -> object:
    field = model.model_fields.get("type")
    return None if field is None else field.default


def _models_in(annotation: object) -> list[type[BaseModel]]:
    """Every pydantic model an annotation can hold (through lists, mappings, unions)."""
    import typing

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    out: list[type[BaseModel]] = []
    for arg in typing.get_args(annotation):
        out += [m for m in _models_in(arg) if m not in out]
    return out


def _described_field_error(loc: Loc, error: MissionFieldError) -> list[str]:
    prefix = format_location(loc)
    path = f"{prefix}.{error.path}" if prefix else error.path
    return [f"{path}: {error.message}"]


def _written_at(loc: Loc, data: object) -> Loc:
    """Where the file itself gives the value at ``loc``: ``vehicle_defaults...`` for a key
    that every vehicle takes from there (merged into each vehicle before validation), else
    ``loc``. So a typo in vehicle_defaults is reported once, at the line the user wrote."""
    if len(loc) < 3 or loc[0] != "vehicles" or not isinstance(loc[1], int):
        return loc
    if not isinstance(data, Mapping):
        return loc  # None or a document that is no mapping: there is nothing to look up
    try:
        vehicles, defaults = data["vehicles"], data["vehicle_defaults"]
        if not isinstance(vehicles, (Sequence, Mapping)):
            return loc  # not indexable: the TypeError of vehicles[i]
        own = vehicles[loc[1]]
    except (KeyError, IndexError, TypeError):
        return loc
    own_path, default_path = _keys_along(own, loc[2:]), _keys_along(defaults, loc[2:])
    if own_path is None and default_path is not None:
        return ("vehicle_defaults", *default_path)
    return loc


def _keys_along(node: object, parts: Loc) -> Loc | None:
    """The keys of ``parts`` that ``node`` holds in turn (a union's tag, e.g. ``quadrotor``
    where ``type: quadrotor`` is given, is skipped), or None if one is not there."""
    out: list[str | int] = []
    for part in parts:
        if isinstance(node, dict) and part in node:
            out.append(part)
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            out.append(part)
            node = node[part]
        elif not (
            part in _union_tags() and isinstance(node, dict) and node.get("type", part) == part
        ):
            return None
    return tuple(out)


@functools.lru_cache(maxsize=1)
def _union_tags() -> frozenset[str]:
    """The ``type`` tags of the schema's union members (``box``, ``quadrotor``, ...)."""
    seen: set[type[BaseModel]] = set()
    todo: list[type[BaseModel]] = [Mission]
    while todo:
        model = todo.pop()
        if model not in seen:
            seen.add(model)
            todo += [m for f in model.model_fields.values() for m in _models_in(f.annotation)]
    return frozenset(str(t) for t in map(_tag, seen) if isinstance(t, str))


def _describe(err: ErrorDetails, data: object = None) -> list[str]:
    """The lines of one pydantic error (a cross-field check may report several at once)."""
    loc = tuple(err.get("loc", ()))
    kind = err.get("type", "")
    ctx = err.get("ctx") or {}
    inner = ctx.get("error")
    if isinstance(inner, MissionFieldErrors):
        return [line for e in inner.errors for line in _described_field_error(loc, e)]
    if isinstance(inner, MissionFieldError):
        return _described_field_error(loc, inner)
    path = format_location(_written_at(_shown(loc), data)) or "(top level)"
    if kind == "extra_forbidden":
        return [_unknown_key(loc, path)]
    if kind == "missing":
        return [f"{path}: required field is missing"]
    if kind == "union_tag_invalid":  # the same words as a Literal type's
        tags = str(ctx.get("expected_tags", "")).split(", ")
        expected = " or ".join((", ".join(tags[:-1]), tags[-1])) if len(tags) > 1 else tags[0]
        return [f"{path}.type: Input should be {expected} (got {ctx.get('tag')!r})"]
    if kind == "number_not_boolean":
        return [f"{path}: {err.get('msg')}"]
    msg = err.get("msg", "invalid value")
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    got = err.get("input")
    shown = repr(got)
    if len(shown) > 60:
        shown = shown[:57] + "..."
    return [f"{path}: {msg} (got {shown})" if kind != "model_type" else f"{path}: {msg}"]


_MAX_PROBLEMS_LISTED = 25


def _bad_input(source: str, problems: list[str]) -> BadInput:
    """One message naming every problem, one ``field.path: what is wrong`` per line."""
    if len(problems) == 1:
        return BadInput(f"{source}: {problems[0]}")
    shown = problems[:_MAX_PROBLEMS_LISTED]
    listed = "".join(f"\n  {p}" for p in shown)
    more = len(problems) - len(shown)
    tail = f"\n  ... and {more} more" if more else ""
    return BadInput(f"{source}: {len(problems)} problems:{listed}{tail}")


def mission_from_dict(data: object, source: str = "mission") -> Mission:
    """Validate a parsed mission document.

    Raises
    ------
    BadInput
        Naming every problem pydantic found, one ``field.path: what is wrong`` per line, so a
        user fixes a file in one pass instead of one error per run.
    """
    if not isinstance(data, dict):
        raise BadInput(
            f"{source}: a mission must be a YAML mapping with 'vehicles', got {type(data).__name__}"
        )
    try:
        return Mission.model_validate(data)
    except ValidationError as exc:
        problems = [line for err in exc.errors() for line in _describe(err, data)]
        raise _bad_input(source, list(dict.fromkeys(problems))) from None
    except MissionFieldErrors as exc:
        raise _bad_input(source, [str(e) for e in exc.errors]) from None
    except MissionFieldError as exc:
        raise BadInput(f"{source}: {exc}") from None
    except RecursionError:
        raise BadInput(f"{source}: the document nests too deeply") from None


def mission_from_text(text: str, source: str = "mission") -> Mission:
    """Parse and validate mission YAML text.

    Parameters
    ----------
    text : str
        The YAML document.
    source : str
        What to call it in messages (a file name, say).

    Returns
    -------
    Mission
        The validated mission, vehicle defaults merged into each vehicle.

    Raises
    ------
    BadInput
        Naming every field that is wrong.

    Examples
    --------
    >>> m = mission_from_text('''
    ... vehicles:
    ...   - {name: a, start: [0, 0, 1], goal: [10, 0, 1]}
    ...   - {name: b, start: [0, 3, 1], goal: [10, 3, 1]}
    ... ''')
    >>> m.names, m.clearance
    (['a', 'b'], 1.0)
    >>> mission_from_text("vehicles: []", "m.yaml")
    Traceback (most recent call last):
    ...
    fleetsync.mission.errors.BadInput: m.yaml: vehicles: a cooperative mission needs at least 2 vehicles, got 0
    """
    return mission_from_dict(_parse_yaml(text, source), source)


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file.

    Raises
    ------
    BadInput
        The file is missing, unreadable, not YAML, or breaks a rule of the schema.
    """
    p = Path(path)
    source = str(path)
    if not p.exists():
        raise BadInput(f"{source}: no such file")
    if p.is_dir():
        raise BadInput(f"{source}: is a folder, expected a mission YAML file")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise BadInput(f"{source}: cannot read: {exc.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise BadInput(f"{source}: {len(raw)} bytes is too large for a mission file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise BadInput(f"{source}: not a UTF-8 text file (byte {exc.start})") from None
    if "\x00" in text:
        raise BadInput(f"{source}: binary data, not a YAML text file")
    return mission_from_text(text, source)
