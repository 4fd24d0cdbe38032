"""The loader: build a mission tree from ``"package.module:function"`` or ``"path/file.py:function"``.

Why: users write missions as plain Python functions returning a py_trees root and run them by
name, without registering anything. The loader resolves the function, hands it the context it
asks for (robot, detector, scenario-derived defaults) and the user's keyword arguments, and
turns every way this can go wrong into one clear :class:`TreeLoadError`. A factory may
return a bare root or a :class:`trees.mission.Mission` (the root and what it is).
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import sys
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional

import py_trees

from trees.mission import Mission, as_mission

DEFAULT_TREE = "trees.missions:find_object"
#: The attribute a factory taking ``**kwargs`` may set to the names it takes there: those are
#: then its parameters (passed from the context, listed in errors) and no others are.
KEYWORDS_ATTRIBUTE = "keyword_names"


class TreeLoadError(ValueError):
    """A tree spec that cannot be resolved or called."""


def resolve(spec: str) -> Callable[..., Any]:
    """Resolves a tree spec to its factory function.

    Args:
        spec: ``"package.module:function"`` or ``"path/to/file.py:function"``; a bare
            ``"function"`` names a mission in ``trees.missions``.

    Returns:
        The callable.

    Raises:
        TreeLoadError: missing module or file, missing function, or not callable.
    """
    if ":" not in spec:
        module_part, func_name = "trees.missions", spec
    else:
        module_part, func_name = spec.rsplit(":", 1)
    if not module_part or not func_name:
        raise TreeLoadError(f"bad tree spec {spec!r}: expected 'package.module:function' or 'file.py:function'")
    if module_part.endswith(".py") or "/" in module_part or "\\" in module_part:
        path = Path(module_part)
        if not path.is_file():
            raise TreeLoadError(f"tree file not found: {path}")
        module_name = f"treehound_user_{abs(hash(str(path.resolve())))}"
        loader_spec = importlib.util.spec_from_file_location(module_name, path)
        if loader_spec is None or loader_spec.loader is None:
            raise TreeLoadError(f"cannot import {path} as Python")
        module = importlib.util.module_from_spec(loader_spec)
        sys.modules[module_name] = module
        try:
            loader_spec.loader.exec_module(module)
        except Exception as error:
            sys.modules.pop(module_name, None)
            raise TreeLoadError(f"error while importing {path}: {type(error).__name__}: {error}") from None
    else:
        try:
            module = importlib.import_module(module_part)
        except ModuleNotFoundError as error:
            raise TreeLoadError(f"no module named {module_part!r} ({error})") from None
        except Exception as error:
            raise TreeLoadError(f"error while importing {module_part}: {type(error).__name__}: {error}") from None
    func = getattr(module, func_name, None)
    if func is None:
        public = [n for n, v in vars(module).items() if callable(v) and not n.startswith("_")
                  and getattr(v, "__module__", None) == module.__name__]
        raise TreeLoadError(f"{module_part} has no function {func_name!r} (it has: {', '.join(sorted(public)) or 'none'})")
    if not callable(func):
        raise TreeLoadError(f"{module_part}:{func_name} is not callable")
    return func


def _check_kind(spec: str, func: Callable[..., Any]) -> None:
    """Refuses a callable that cannot build a tree whatever it is given: a function of the
    interpreter or of a C extension (``os:getcwd``), or a class that is not a behaviour."""
    if inspect.isclass(func):
        if not issubclass(func, (py_trees.behaviour.Behaviour, Mission)):
            raise TreeLoadError(f"{spec} is the class {func.__name__}, not a mission factory (a function returning "
                                "a Mission or a py_trees behaviour, or a behaviour class)")
    elif inspect.isbuiltin(func) or (inspect.isroutine(func) and not (inspect.isfunction(func)
                                                                      or inspect.ismethod(func))):
        raise TreeLoadError(f"{spec} is a built-in function, not a mission factory (a Python function returning "
                            "a Mission or a py_trees behaviour)")


def _keywords(spec: str, func: Callable[..., Any], context: Mapping[str, Any],
              args: Mapping[str, Any]) -> dict[str, Any]:
    """The keywords the factory is called with: the context values it takes, then the user's arguments.

    Raises:
        TreeLoadError: an argument it does not take, or a required parameter nobody gives.
    """
    try:
        signature = inspect.signature(func)
    except (TypeError, ValueError):
        raise TreeLoadError(f"cannot inspect the parameters of {spec}") from None
    params = signature.parameters
    # A factory whose **kwargs take only certain names says which (find_object: its settings' names).
    declared = tuple(getattr(func, KEYWORDS_ATTRIBUTE, ()))
    takes_kwargs = not declared and any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    names = [n for n, p in params.items() if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD,
                                                         inspect.Parameter.KEYWORD_ONLY)]
    names += [n for n in declared if n not in names]
    unknown = [k for k in args if k not in names and not takes_kwargs]
    if unknown:
        raise TreeLoadError(f"{spec} has no parameter {', '.join(repr(u) for u in unknown)} "
                            f"(parameters: {', '.join(names)})")
    kwargs = {k: v for k, v in context.items() if k in names or takes_kwargs}
    kwargs.update(args)
    try:
        signature.bind(**kwargs)
    except TypeError as error:
        raise TreeLoadError(f"cannot call {spec}: {error}") from None
    return kwargs


def check_factory(spec: str, func: Callable[..., Any], context_names: Iterable[str] = (),
                  args: Optional[Mapping[str, Any]] = None) -> None:
    """Checks, without calling it, what :func:`load_mission` would refuse before calling the
    factory ``func`` that ``spec`` resolved to (:func:`resolve`): a callable that cannot be a
    mission factory, an argument it does not take, or a parameter that neither the context
    nor the arguments give. For callers that must refuse a bad tree before any work (a
    suite of hundreds of episodes).

    Args:
        spec: the spec, for the messages.
        func: what :func:`resolve` returned for it.
        context_names: the names the caller's context will offer (their values do not matter).
        args: the user's keyword arguments.

    Raises:
        TreeLoadError: as :func:`load_mission` would before calling the factory.
    """
    _check_kind(spec, func)
    _keywords(spec, func, dict.fromkeys(context_names), dict(args or {}))


def load_mission(spec: str, context: Optional[Mapping[str, Any]] = None,
                 args: Optional[Mapping[str, Any]] = None) -> Mission:
    """Builds a mission by calling the factory named by ``spec``.

    Args:
        spec: see :func:`resolve`.
        context: values offered to the factory (``robot``, ``detector``, ``target_class``,
            ``vantage_points``, ...); each is passed only if the factory has that parameter.
        args: the user's keyword arguments; each must be a parameter of the factory (or one of
            the names in its ``keyword_names``).

    Returns:
        The :class:`~trees.mission.Mission`: the factory's own, or a custom one around the
        root it returned.

    Raises:
        TreeLoadError: unresolvable spec, a callable that cannot be a factory (a built-in
            function, a class that is not a behaviour), an unknown or missing argument, an
            argument the factory rejects (its ``ValueError``/``TypeError``), or a result that
            is neither a Mission nor a behaviour.
    """
    func = resolve(spec)
    _check_kind(spec, func)
    kwargs = _keywords(spec, func, dict(context or {}), dict(args or {}))
    try:
        root = func(**kwargs)
    except (ValueError, TypeError) as error:
        raise TreeLoadError(f"{spec} rejected its arguments: {error}") from None
    if not isinstance(root, (Mission, py_trees.behaviour.Behaviour)):
        raise TreeLoadError(f"{spec} returned {type(root).__name__}, not a py_trees behaviour or a Mission")
    return as_mission(root)


def load_tree(spec: str, context: Optional[Mapping[str, Any]] = None,
              args: Optional[Mapping[str, Any]] = None) -> py_trees.behaviour.Behaviour:
    """The root of :func:`load_mission`'s mission (for callers that only tick it)."""
    return load_mission(spec, context, args).root
