"""Name -> class registries (element pairs, time steppers): one place maps a name to a class."""
from __future__ import annotations


class Registry:
    """Classes registered under their ``name`` attribute; ``key`` is the case key that
    selects one (used in the error message)."""

    def __init__(self, key: str):
        self.key = key
        self._classes: dict[str, type] = {}

    def register(self, cls):
        """Class decorator: make ``cls`` available under ``cls.name``."""
        self._classes[cls.name] = cls
        return cls

    def get(self, name: str):
        """The class registered as ``name`` (a KeyError lists the known names)."""
        try:
            return self._classes[name]
        except KeyError:
            raise KeyError(f"{self.key} = {name!r}: unknown; registered: "
                           + ", ".join(sorted(self._classes))) from None

    def all(self) -> dict[str, type]:
        return dict(self._classes)
