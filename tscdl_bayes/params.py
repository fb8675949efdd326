"""Parameters: what every setting accepts, and the one ``get_params`` every estimator shares.

Each configurable class declares, next to its ``__init__``, a class-level ``param_specs`` dict mapping each keyword
to a :class:`Spec` (a type and a range or a list of choices)::

    class MyModel(ChangepointModel):
        param_specs = {"window": Int(lo=1), "alpha": Float(gt=0), "noise": Choice("diag", "lowrank")}

``tscdl_bayes.config`` checks every key of a preset against these specs before any work starts, and
:meth:`Parameterised.check_params` checks an object built in Python the same way (``Segmenter.fit`` calls it), so
a bad setting is one :class:`~tscdl_bayes.errors.OptionError` line naming the key, the bad value and what is
allowed. A class whose module cannot hold its specs can be given them by name with :func:`register_specs`.

:class:`Parameterised` is the scikit-learn-style parameter protocol (``get_params``, ``set_params``, ``clone``,
``__repr__``) read from the ``__init__`` signature; segmenters, change-point models and clusterers all use it.
"""

from __future__ import annotations

import copy
import functools
import inspect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from tscdl_bayes.errors import InputError, OptionError

__all__ = [
    "Spec", "Int", "Float", "Bool", "Str", "Choice", "Optional", "OneOf", "Pair", "Anything",
    "specs_of", "register_specs", "check_value", "Parameterised", "inherit_keywords",
]


class Spec:
    """What one setting accepts. ``convert(value)`` returns the (normalised) value or raises ``ValueError``."""

    allowed: str = ""

    def convert(self, value: Any) -> Any:  # pragma: no cover - interface
        raise NotImplementedError

    def bad_values(self) -> list[Any]:
        """Values this spec rejects (for the table-driven test of every preset key)."""
        return []


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@dataclass(frozen=True)
class Int(Spec):
    """An integer in [lo, hi] (either bound optional)."""

    lo: int | None = None
    hi: int | None = None

    @property
    def allowed(self) -> str:
        return "an integer" + _range_text(self.lo, self.hi, False, False)

    def convert(self, value):
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer() and not isinstance(value, bool):
                value = int(value)
            else:
                raise ValueError
        if (self.lo is not None and value < self.lo) or (self.hi is not None and value > self.hi):
            raise ValueError
        return int(value)

    def bad_values(self):
        out = ["many", 2.5]
        if self.lo is not None:
            out.append(self.lo - 1)
        if self.hi is not None:
            out.append(self.hi + 1)
        return out


@dataclass(frozen=True)
class Float(Spec):
    """A finite number in a range: ``ge``/``gt`` below, ``le``/``lt`` above (ints are accepted and converted)."""

    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None

    @property
    def allowed(self) -> str:
        lo, lo_open = (self.gt, True) if self.gt is not None else (self.ge, False)
        hi, hi_open = (self.lt, True) if self.lt is not None else (self.le, False)
        return "a number" + _range_text(lo, hi, lo_open, hi_open)

    def convert(self, value):
        if not _is_number(value) or not math.isfinite(value):
            raise ValueError
        value = float(value)
        if ((self.ge is not None and value < self.ge) or (self.gt is not None and value <= self.gt)
                or (self.le is not None and value > self.le) or (self.lt is not None and value >= self.lt)):
            raise ValueError
        return value

    def bad_values(self):
        out = ["high", True, float("inf")]
        if self.ge is not None:
            out.append(self.ge - 1.0)
        if self.gt is not None:
            out.append(self.gt)
        if self.le is not None:
            out.append(self.le + 1.0)
        if self.lt is not None:
            out.append(self.lt)
        return out


def _fmt(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _range_text(lo, hi, lo_open, hi_open) -> str:
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f" {'>' if lo_open else '>='} {_fmt(lo)}"
    if lo is None:
        return f" {'<' if hi_open else '<='} {_fmt(hi)}"
    return f" in {'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"


@dataclass(frozen=True)
class Bool(Spec):
    allowed: str = "true or false"

    def convert(self, value):
        if not isinstance(value, bool):
            raise ValueError
        return value

    def bad_values(self):
        return [1, "yes"]


@dataclass(frozen=True)
class Str(Spec):
    allowed: str = "a string"

    def convert(self, value):
        if not isinstance(value, str):
            raise ValueError
        return value

    def bad_values(self):
        return [1]


class Choice(Spec):
    """One of a fixed list of strings."""

    def __init__(self, *choices: str):
        self.choices = tuple(choices)

    @property
    def allowed(self) -> str:
        return "one of " + ", ".join(self.choices)

    def convert(self, value):
        if not isinstance(value, str) or value not in self.choices:
            raise ValueError
        return value

    def bad_values(self):
        return ["bogus", 3]

    def __repr__(self):
        return f"Choice{self.choices!r}"


@dataclass(frozen=True)
class Optional(Spec):
    """``spec`` or None (Python only: TOML has no null; the class default stands for it)."""

    spec: Spec

    @property
    def allowed(self) -> str:
        return f"{self.spec.allowed} (or None)"

    def convert(self, value):
        return None if value is None else self.spec.convert(value)

    def bad_values(self):
        return self.spec.bad_values()


class OneOf(Spec):
    """The first of ``specs`` that accepts the value."""

    def __init__(self, *specs: Spec):
        self.specs = specs

    @property
    def allowed(self) -> str:
        return " or ".join(s.allowed for s in self.specs)

    def convert(self, value):
        for s in self.specs:
            try:
                return s.convert(value)
            except ValueError:
                continue
        raise ValueError

    def bad_values(self):
        out = []
        for v in ("bogus", -1.0, 1e9, [1]):
            try:
                self.convert(v)
            except ValueError:
                out.append(v)
        return out


@dataclass(frozen=True)
class Pair(Spec):
    """Two values, each accepted by ``spec`` (a TOML array or a Python tuple); returned as a tuple."""

    spec: Spec

    @property
    def allowed(self) -> str:
        return f"two values, each {self.spec.allowed}"

    def convert(self, value):
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
            raise ValueError
        return tuple(self.spec.convert(v) for v in value)

    def bad_values(self):
        return [1.0, [1.0, 2.0, 3.0]]


@dataclass(frozen=True)
class Anything(Spec):
    """No check (for keywords that are objects, such as a segmenter's components)."""

    allowed: str = "anything"

    def convert(self, value):
        return value


# -- where specs are found ----------------------------------------------------------------------------------------------
_REGISTERED: dict[str, dict[str, Spec]] = {}


def register_specs(qualified_name: str, specs: dict[str, Spec]) -> None:
    """Give the class ``"package.module:Class"`` its specs from outside its module (merged over its own)."""
    _REGISTERED[qualified_name] = dict(specs)


def specs_of(cls: type) -> dict[str, Spec]:
    """The specs of ``cls``: ``param_specs`` of the class and its bases (the class's own win), then registered ones.
    A base's spec is inherited only for a keyword ``cls`` still takes (a subclass may drop an option of its base:
    the SLDS takes no ``substates`` of the AR-HMM)."""
    names = set(cls.param_names()) if hasattr(cls, "param_names") else None
    out: dict[str, Spec] = {}
    for klass in reversed(cls.__mro__):
        own = {**(klass.__dict__.get("param_specs", {}) or {}),
               **_REGISTERED.get(f"{klass.__module__}:{klass.__qualname__}", {})}
        if klass is not cls and names is not None:
            own = {k: v for k, v in own.items() if k in names}
        out.update(own)
    return out


def check_value(key: str, spec: Spec, value: Any, where: str | None = None) -> Any:
    """``value`` converted by ``spec``, or an OptionError naming ``key``, ``value`` and what is allowed."""
    try:
        return spec.convert(value)
    except (ValueError, TypeError):
        raise OptionError(key, value, spec.allowed, where) from None


# -- the parameter protocol -------------------------------------------------------------------------------------------
class Parameterised:
    """scikit-learn-style parameters from the ``__init__`` signature: ``get_params``, ``set_params``, ``clone``."""

    #: keyword -> Spec (see the module docstring); subclasses add theirs
    param_specs: ClassVar[dict[str, Spec]] = {}

    @classmethod
    def param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        kinds = (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
        return [p.name for p in sig.parameters.values() if p.name != "self" and p.kind in kinds]

    @classmethod
    def param_defaults(cls) -> dict[str, Any]:
        """Each keyword's default in ``__init__`` (``inspect.Parameter.empty`` for a required one)."""
        sig = inspect.signature(cls.__init__)
        return {name: sig.parameters[name].default for name in cls.param_names()}

    def get_params(self, deep: bool = False) -> dict[str, Any]:
        """Every ``__init__`` keyword and its value; ``deep`` also expands components into their own params
        (``{"class": name, **params}``)."""
        out = {name: getattr(self, name) for name in self.param_names()}
        if deep:
            out = {k: {"class": type(v).__name__, **v.get_params(deep=True)} if isinstance(v, Parameterised) else v
                   for k, v in out.items()}
        return out

    def set_params(self, **params: Any):
        valid = set(self.param_names())
        for key, value in params.items():
            if key not in valid:
                raise InputError(type(self).__name__, f"no parameter {key!r}", f"valid: {', '.join(sorted(valid))}")
            setattr(self, key, value)
        return self

    def clone(self):
        """A new unfitted object with the same parameters (components cloned too)."""
        params = {k: v.clone() if isinstance(v, Parameterised) else copy.deepcopy(v)
                  for k, v in self.get_params().items()}
        return type(self)(**params)

    def check_params(self, prefix: str = "", where: str | None = None) -> None:
        """Check every parameter that has a spec (components too); an OptionError names the first bad one."""
        specs = specs_of(type(self))
        for name in self.param_names():
            value = getattr(self, name)
            if isinstance(value, Parameterised):
                value.check_params(prefix=f"{prefix}{name}.", where=where)
            elif name in specs:
                check_value(f"{prefix}{name}", specs[name], value, where or type(self).__name__)

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


def inherit_keywords(base: type, drop: Sequence[str] = ()):
    """Decorate a subclass's ``__init__(self, *, <its own keywords>, **inherited)`` that hands ``inherited`` to
    ``base.__init__``, so that the base's keywords and defaults are declared once, in the base.

    The signature :class:`Parameterised` reads (``param_names``, ``param_defaults``, ``get_params``, ``clone``)
    becomes the base's keyword-only arguments less ``drop``, in the base's order, then the subclass's own; an own
    keyword named as one of the base's replaces its default in place. Any other keyword is a TypeError, as with a
    written-out signature.
    """
    dropped = frozenset(drop)

    def decorate(init):
        sig = inspect.signature(init)
        own = {p.name: p for p in sig.parameters.values() if p.kind is inspect.Parameter.KEYWORD_ONLY}
        inherited = [p for p in inspect.signature(base.__init__).parameters.values()
                     if p.kind is inspect.Parameter.KEYWORD_ONLY and p.name not in dropped]
        names = {p.name for p in inherited}
        keywords = [own.get(p.name, p) for p in inherited] + [p for name, p in own.items() if name not in names]
        allowed = frozenset(p.name for p in keywords)

        @functools.wraps(init)
        def __init__(self, **kwargs):
            for key in kwargs:
                if key not in allowed:
                    raise TypeError(f"{init.__qualname__}() got an unexpected keyword argument {key!r}")
            init(self, **kwargs)

        __init__.__signature__ = sig.replace(parameters=[next(iter(sig.parameters.values())), *keywords])
        return __init__

    return decorate
